# The study of issue #40: the paper's box, its initial state and its run
# count. N = 400000 (L = 92, the 64^3 grid of cells 1.4375), the paper's
# random placement (init.placement: random, the default from init 0.4) and
# its elastic relaxation of 50 time units (docs/study/relaxation.md: the
# particle S(k) of the smallest shells and the void fraction reach their
# plateau by t = 10 from a random placement), mu = 0.10 and 0.15 with ten
# runs each, to t = 3000. The paper's fixed step dt = 0.0005 throughout
# (no dt_max: the exact-collision engine has not landed, and the study's
# step check found the late exponent moving by -0.03 from 24 to 12 steps
# a contact); the event engine (auto) carries the dilute late stage. The
# data live outside the work tree, at a fixed path, so the study resumes
# from its checkpoints and cache entries across sessions on one machine.
name: paper-study
data: ../../grancool-data/paper-study
init:
  n: 400000
  density: 0.514
  placement: random
ensemble:
  mu: [0.10, 0.15]
  seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
protocol:
  t_relax: 50.0
  t_end: 3000.0
  dt: 0.0005
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 64
analysis:
  t_min: 10.0
  haff_t_max: 2.0
