# The control of box8.yaml: the paper's box (N = 400000, L = 92, 64^3 cells
# of 1.4375) with box8's step, md 0.5's default adaptive rule (12 base
# steps a contact, dt_max 0.004), against paper-long.yaml's 24 and 0.002.
# Its lengths against paper-long's say what the step changes; box8's
# against its own say what the box changes.
name: paper-long-nc12
data: ../../grancool-data/study
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 400000
  density: 0.514
ensemble:
  mu: [0.10]
  seeds: [1, 2, 3, 4]
protocol:
  t_relax: 10.0
  t_end: 3000.0
  dt: 0.0005
  dt_max: 0.004
  dt_steps_per_contact: 12.0
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 64
analysis:
  t_min: 10.0
  haff_t_max: 2.0
