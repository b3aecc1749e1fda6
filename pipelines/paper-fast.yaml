# The paper's study (N = 400000, L = 92, a 64³ grid, mu = 0.10 and 0.15, ten
# runs each) with the adaptive time step: dt grows from the paper's 0.0005
# up to dt_max = 0.004 as the gas cools (validated against the fixed step in
# pipelines/dt-fixed.yaml and dt-rule.yaml; see the README for the measured
# speed-up and run time). The initial states are the cache entries of
# paper.yaml; md and the later stages have their own.
name: paper-fast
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
  dt_max: 0.004
  dt_steps_per_contact: 12.0
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 64
analysis:
  t_min: 10.0
  haff_t_max: 2.0
