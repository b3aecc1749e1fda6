# The paper's study: N = 400000 at number density 0.514 (L = 92, a 64³
# grid), mu = 0.10 and 0.15, ten runs each. 2.8e11 particle-steps a run: at
# the engine rates measured on a 2-core machine (42 M particle-steps/s hot,
# 85 M cooled, at N = 400000) about an hour a run, a day for all twenty.
name: paper
data: ../data
init:
  n: 400000
  density: 0.514
ensemble:
  mu: [0.10, 0.15]
  seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
protocol:
  t_relax: 50.0
  t_end: 300.0
  dt: 0.0005
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 64
analysis:
  t_min: 10.0
  haff_t_max: 2.0
