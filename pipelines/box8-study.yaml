# Issue #40 item 3: the box eight times larger (N = 3200000, L = 184, the
# 128^3 grid of cells 1.437) with the protocol of paper-study.yaml (the
# paper's random placement, t_relax 50, the fixed dt 0.0005, the auto
# engine), mu = 0.10, four seeds to t = 10^4, so that the pair
# paper-study -> box8-study differs in the box alone (to t = 3000; the
# paper's box is not run past it). Not started: estimated from the paper-box
# members (about 24 min each on this machine's two cores, beside other
# work) at about 8 h a member, most of it the late stage at the fixed
# step: 32 h for the four, several sessions. Resumable at the data path
# below across sessions on one machine; commit each finished member's
# tables (scripts/study-members.sh) as it ends.
name: box8-study
data: ../../grancool-data/box8-study
init:
  n: 3200000
  density: 0.514
  placement: random
ensemble:
  mu: [0.10]
  seeds: [1, 2, 3, 4]
protocol:
  t_relax: 50.0
  t_end: 10000.0
  dt: 0.0005
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  m: 128
analysis:
  t_min: 10.0
  haff_t_max: 2.0
