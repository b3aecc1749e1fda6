# Exact collisions at the adaptive step: the eight initial states of
# dt-rule.yaml (N = 20000, mu = 0.1, t_relax 10, to t = 300, dt_max 8 dt,
# n_c 12, the auto engine) with protocol.collisions: exact, the one
# difference. Compared with dt-rule.yaml (the collisions alone) and with
# dt-fixed.yaml (the paper's fixed step); docs/benchmarks.md gives both.
name: collisions-exact-rule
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
  collisions: exact
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
