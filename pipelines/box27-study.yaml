# Issue #40 item 3: the box 27 times larger than the paper's (N = 10800000,
# L = 276, the 192^3 grid of cells 1.4375) with the protocol of
# paper-study.yaml (the paper's random placement, t_relax 50, the fixed dt
# 0.0005, the auto engine), mu = 0.10, one seed to t = 3×10^4. Not run:
# `grancool run pipelines/box27-study.yaml --dry-run --costs-from
# pipelines/paper-study.yaml` estimates it from the paper-box members' cost
# records (docs/study/STUDY.md gives the figure and the measured hot step
# rate at this N).
name: box27-study
data: ../../grancool-data/box27-study
init:
  n: 10800000
  density: 0.514
  placement: random
ensemble:
  mu: [0.10]
  seeds: [1]
protocol:
  t_relax: 50.0
  t_end: 30000.0
  dt: 0.0005
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 192
analysis:
  t_min: 10.0
  haff_t_max: 2.0
