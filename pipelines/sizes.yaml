# The box-size check of the length analysis in one pipeline: N = 12000,
# 50000 and 100000 at the paper's density (L = 28.6, 46.0, 57.9), two seeds
# each, mu = 0.1, the adaptive step, to t = 300. Each size is analysed on its
# own (results/sizes/n<N>/) and results/sizes/sizes/ compares them: where a
# smaller box leaves the largest box's curve, that box limits the growth.
# The md runs of N = 50000 and 100000 are the cache entries of
# sizes-50k.yaml and sizes-100k.yaml.
name: sizes
data: ../data
init:
  n: 12000
  density: 0.514
ensemble:
  n: [12000, 50000, 100000]
  mu: [0.1]
  seeds: [1, 2]
protocol:
  t_relax: 10.0
  t_end: 300.0
  dt: 0.0005
  dt_max: 0.002
  dt_steps_per_contact: 24.0
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
