# The event engine with exact collisions against the stepped engine, the
# paper's protocol at N = 50000 (#38, "same physics"): eight initial
# states (the random placement, mu = 0.1, t_relax 50, the paper's fixed dt,
# to t = 1000) run with protocol.engine: stepped (every contact stepped at
# dt = 0.0005). This file runs the same states with the auto
# engine and exact collisions. Both share one data folder outside the work
# tree, so the initial states are made once:
#   grancool run pipelines/engines-paper-stepped.yaml --jobs 2
#   grancool run pipelines/engines-paper-exact.yaml --jobs 2
#   grancool compare pipelines/engines-paper-stepped.yaml pipelines/engines-paper-exact.yaml
# docs/benchmarks.md ("The engines' ensembles compared") gives the result.
name: engines-paper-exact
data: ../../grancool-data/engines-paper
init:
  n: 50000
  density: 0.514
  placement: random
ensemble:
  mu: [0.1]
  seeds: [1, 2, 3, 4, 5, 6, 7, 8]
protocol:
  t_relax: 50.0
  t_end: 1000.0
  dt: 0.0005
  engine: auto
  collisions: exact
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
