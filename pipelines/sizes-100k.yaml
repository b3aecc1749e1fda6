# The box-size check of the length analysis: N = 100000 at the paper's density
# (L = 57.9), two seeds, the protocol and grid of dt-rule.yaml (N = 20000),
# the adaptive step. Where the lengths of a smaller box leave the common
# curve, that box limits the growth.
name: sizes-100k
data: ../data
init:
  n: 100000
  density: 0.514
ensemble:
  mu: [0.1]
  seeds: [1, 2]
protocol:
  t_relax: 10.0
  t_end: 300.0
  dt: 0.0005
  dt_max: 0.002
  dt_steps_per_contact: 24.0
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
