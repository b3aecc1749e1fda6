# The paper's protocol (paper-long.yaml) in a box of side 58 (N = 100000,
# 40^3 cells of 1.448): with the half box (L = 46) and the paper's (L = 92),
# a third size for where the box starts to limit L_v, in units of L.
name: paper-long-l58
data: ../../grancool-data/study
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 100000
  density: 0.514
ensemble:
  mu: [0.10]
  seeds: [1, 2, 3, 4, 5, 6, 7, 8]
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
  m: 40
analysis:
  t_min: 10.0
  haff_t_max: 2.0
