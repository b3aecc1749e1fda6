# The engines compared (grancool-md docs, "Engines"): the same eight initial
# states (N = 20000, mu = 0.1, t_relax 10, to t = 300 at the adaptive step of
# paper-fast.yaml) run with protocol.engine: auto. `grancool compare
# pipelines/engine-stepped.yaml pipelines/engine-auto.yaml` tests T,
# kurtosis and every length per time (Welch and paired); docs/benchmarks.md
# gives the result.
name: engine-auto
data: ../data
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 20000
  density: 0.514
ensemble:
  mu: [0.1]
  seeds: [1, 2, 3, 4, 5, 6, 7, 8]
protocol:
  t_relax: 10.0
  t_end: 300.0
  dt: 0.0005
  dt_max: 0.004
  dt_steps_per_contact: 12.0
  engine: auto
  thermo_every: 200
  snapshots_per_decade: 5
  snapshot_t_min: 0.1
grid:
  cell_side: 1.4375
analysis:
  t_min: 10.0
  haff_t_max: 2.0
