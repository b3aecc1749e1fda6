# The grid check of the length analysis: the snapshots of dt-rule.yaml
# (the same md cache entries) coarse-grained at twice the paper's cell side
# (2.875, a 12^3 grid). If the lengths are the field's and not the grid's,
# the growth exponents of the two agree within their errors.
name: dt-rule-cell2
data: ../data
init:
  # As published in docs/study (init 0.3): the lattice melted by Monte
  # Carlo. The paper's random placement is the default (init 0.4).
  placement: melted
  n: 20000
  density: 0.514
ensemble:
  mu: [0.1]
  seeds: [1, 2, 3, 4]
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
  cell_side: 2.875
analysis:
  t_min: 10.0
  haff_t_max: 2.0
