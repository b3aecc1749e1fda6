# paper-long-nc12.yaml's members (the same cache entries: only the scale
# stage runs) analysed over the window clear of grid and box only, t =
# 251-1000 (docs/study/EARLIER.md): the collapse of C and S and the Porod
# tail there at mu = 0.1, as paper-long-mu015-late.yaml does at 0.15.
name: paper-long-nc12-late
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
  t_min: 251.0
  t_max: 1000.0
  haff_t_max: 2.0
