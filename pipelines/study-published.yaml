# The earlier, published study of docs/study/EARLIER.md (melted lattice,
# t_relax 10, the adaptive step, 4 runs a pipeline) as a study: its grid,
# box and step checks (each pair's lengths at every time, parted by how
# many errors), every estimator's exponent over its windows (the clear
# window t = 251-1000 first), from the committed tables. It rebuilds the
# comparisons that scripts/study-tables.py wrote into docs/study/TABLES.md
# (frozen there) by grancool study's methods: per-run fits, Student-t.
#   grancool study pipelines/study-published.yaml
name: published
out: ../docs/study/published
mu: 0.1
pipelines:
  - {label: paper-long, file: paper-long.yaml, results: ../docs/study/paper-long}
  - {label: cell2, file: paper-long-cell2.yaml, results: ../docs/study/paper-long-cell2}
  - {label: l46, file: paper-long-l46.yaml, results: ../docs/study/paper-long-l46}
  - {label: l58, file: paper-long-l58.yaml, results: ../docs/study/paper-long-l58}
  - {label: nc12, file: paper-long-nc12.yaml, results: ../docs/study/paper-long-nc12}
  - {label: box8, file: box8.yaml, results: ../docs/study/box8}
baseline: paper-long
estimators: [l_v, l_v_norm, l_vm, l_vm_norm, l_v_int, l_vm_int, l_v_k, l_v_zero, l_rho_k]
windows:
  - {name: clear, from: 251.0, to: 1000.0}
  - {name: from158, from: 158.0, to: 1000.0}
  - {name: last, from: 1000.0, to: 3000.0}
  - {name: paper, from: 10.0, to: 300.0}
systematics:
  - {what: "grid (cell 1.44 -> 2.88)", a: paper-long, b: cell2}
  - {what: "box (L = 46 -> 92)", a: l46, b: paper-long}
  - {what: "box (L = 58 -> 92)", a: l58, b: paper-long}
  - {what: "step (n_c 24, dt_max 0.002 -> n_c 12, dt_max 0.004)", a: paper-long, b: nc12}
  - {what: "box (L = 92 -> 184, at n_c 12)", a: nc12, b: box8}
