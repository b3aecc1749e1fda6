# The relaxation's step (#39 item 4): the paper's protocol (random
# placement, t_relax 50, the fixed dt 0.0005, the auto engine) at N = 20000,
# mu = 0.1, to t = 300, with the elastic relaxation at
# dt_relax = 4 dt (relax-dt: the paper's, dt itself). The three share
# their initial states (the same init cache entries). Run them and compare:
#   grancool run pipelines/relax-dt.yaml && grancool run pipelines/relax-dt2.yaml
#   grancool compare pipelines/relax-dt.yaml pipelines/relax-dt2.yaml
# (docs/timestep.md, "The relaxation's step").
name: relax-dt4
data: ../data
init:
  n: 20000
  density: 0.514
  placement: random
ensemble:
  mu: [0.1]
  # 32 seeds: 8 left the question open.
  seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32]
protocol:
  t_relax: 50.0
  t_end: 300.0
  dt: 0.0005
  dt_relax: 0.002
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
