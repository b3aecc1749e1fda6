# The grid check of paper-long.yaml: the same md cache entries coarse-
# grained at twice the cell side (2.875, a 32^3 grid).
name: paper-long-cell2
data: ../../grancool-data/study
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 400000
  density: 0.514
ensemble:
  mu: [0.10, 0.15]
  seeds: [1, 2, 3, 4]
protocol:
  t_relax: 10.0
  t_end: 3000.0
  dt: 0.0005
  dt_max: 0.002
  dt_steps_per_contact: 24.0
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 32
analysis:
  t_min: 10.0
  haff_t_max: 2.0
