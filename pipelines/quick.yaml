# The README's main job: cooling, clustering and the growth of L_v on a
# 2-core machine in under a minute (18 s measured 2026-12-24 with --jobs 2).
# Four seeds, the fewest a verdict on 1/3 takes (this box is too small for
# one: its late window is empty, and the run says so).
name: quick
data: ../data
init:
  n: 12000
  density: 0.514
ensemble:
  mu: [0.1]
  seeds: [1, 2, 3, 4]
protocol:
  t_relax: 10.0
  t_end: 200.0
  dt: 0.0005
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
