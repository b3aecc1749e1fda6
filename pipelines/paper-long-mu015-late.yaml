# paper-long-mu015.yaml's members (the same cache entries: only the scale
# stage runs) analysed over the window clear of grid and box only, t =
# 251-1000 (docs/study/EARLIER.md): the collapse of C and S and the Porod
# tail there, not over the whole late stage.
# The paper's box (N = 400000, L = 92, the 64^3 grid of cells 1.4375) run
# ten times longer than the paper, to t = 3000, for the late-time growth
# exponents (issue: the paper's question answered). The event engine (auto)
# makes the late stage cheap: one member to t = 3000 in docs/benchmarks.md.
# The relaxation is 10 time units, not the paper's 50 (about 100 collisions
# per particle at T = 1; docs/study/relaxation.md shows the relaxed states
# the same in distribution). The data live outside the work tree, at a fixed path, so a study that
# spans sessions resumes from its checkpoints and cache entries.
name: paper-long-mu015-late
data: ../../grancool-data/study
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 400000
  density: 0.514
ensemble:
  mu: [0.15]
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
  m: 64
analysis:
  t_min: 251.0
  t_max: 1000.0
  haff_t_max: 2.0
