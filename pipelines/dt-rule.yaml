# The time-step study, adaptive step (dt_max = 8 dt, n_c = 12): N = 20000, mu = 0.1,
# eight seeds, to t = 300. Run both and compare:
#   grancool run pipelines/dt-fixed.yaml && grancool run pipelines/dt-rule.yaml
#   grancool compare pipelines/dt-fixed.yaml pipelines/dt-rule.yaml
# The two share their initial states (same init cache entries).
name: dt-rule
data: ../data
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 20000
  density: 0.514
ensemble:
  mu: [0.1]
  seeds: [1, 2, 3, 4, 5, 6, 7, 8]
protocol:
  t_relax: 10.0
  t_end: 300.0
  dt: 0.0005
  dt_max: 0.004
  dt_steps_per_contact: 12.0
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
