# A pipeline small enough for the tests: two members, a few seconds.
name: tiny
data: ../data
init:
  n: 1500
ensemble:
  mu: [0.2]
  seeds: [1, 2]
protocol:
  t_relax: 1.0
  t_end: 3.0
  thermo_every: 100
  snapshots_per_decade: 4
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 0.3
  haff_t_max: 1.0
  n_boot: 200
