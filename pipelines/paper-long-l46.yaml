# The box half the paper's side (N = 50000, L = 46, 32^3 cells of 1.4375),
# the same protocol as paper-long.yaml to t = 3000: where its lengths part
# from the paper's box is where a box of that side starts to limit them,
# and a slowing the two boxes show at the same L_v is not the box's doing.
# The cheap half of the finite-size check (box8.yaml is the other: a box
# eight times the paper's volume).
name: paper-long-l46
data: ../../grancool-data/study
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 50000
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
  m: 32
analysis:
  t_min: 10.0
  haff_t_max: 2.0
