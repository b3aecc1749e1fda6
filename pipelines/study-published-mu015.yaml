# As study-published.yaml at mu = 0.15: the earlier, published study of docs/study/EARLIER.md (melted lattice,
# t_relax 10, the adaptive step, 4 runs a pipeline) as a study: its grid,
# box and step checks (each pair's lengths at every time, parted by how
# many errors), every estimator's exponent over its windows (the clear
# window t = 251-1000 first), from the committed tables. It rebuilds the
# comparisons that scripts/study-tables.py wrote into docs/study/TABLES.md
# (frozen there) by grancool study's methods: per-run fits, Student-t.
#   grancool study pipelines/study-published-mu015.yaml
name: published-mu015
out: ../docs/study/published-mu015
mu: 0.15
pipelines:
  - {label: paper-long, file: paper-long-mu015.yaml, results: ../docs/study/paper-long-mu015}
  - {label: cell2, file: paper-long-mu015-cell2.yaml, results: ../docs/study/paper-long-mu015-cell2}
baseline: paper-long
estimators: [l_v, l_v_norm, l_vm, l_vm_norm, l_v_int, l_vm_int, l_v_k, l_v_zero, l_rho_k]
windows:
  - {name: clear, from: 251.0, to: 1000.0}
  - {name: from158, from: 158.0, to: 1000.0}
  - {name: last, from: 1000.0, to: 3000.0}
  - {name: paper, from: 10.0, to: 300.0}
systematics:
  - {what: "grid (cell 1.44 -> 2.88)", a: paper-long, b: cell2}
