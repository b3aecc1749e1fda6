# The box eight times larger than the paper's (N = 3200000, L = 184, 128^3
# cells of 1.4375): where its lengths part from the paper's box's is where
# the finite size of the paper's box begins. The protocol is paper-long's
# but for the step: md 0.5's default adaptive rule (12 base steps a contact,
# dt_max 0.004), which halves the late stage's steps. Its control,
# paper-long-nc12.yaml, runs the paper's box with the same step, so that
# the step is not mistaken for the box.
name: box8
data: ../../grancool-data/study
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 3200000
  density: 0.514
ensemble:
  mu: [0.10]
  seeds: [1, 2]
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
  m: 128
analysis:
  t_min: 10.0
  haff_t_max: 2.0
