# The paper's question as a study (grancool study): the paper-box study of
# issue #40 (paper-study.yaml: random placement, t_relax 50, the fixed dt,
# N = 400000, to t = 3000) from its committed member tables, beside the
# earlier ensembles of docs/study (melted lattice, t_relax 10, the adaptive
# step), whose pairs measure the step, the cell side and the box. Each
# entry reads committed tables (`results`), so the study reruns from a
# fresh clone:
#   grancool study pipelines/study-paper.yaml
name: paper
out: ../docs/study/paper
mu: 0.1
pipelines:
  - {label: paper, file: paper-study.yaml, results: ../docs/study/paper-study/members}
  - {label: earlier, file: paper-long.yaml, results: ../docs/study/paper-long}
  - {label: nc12, file: paper-long-nc12.yaml, results: ../docs/study/paper-long-nc12}
  - {label: cell2, file: paper-long-cell2.yaml, results: ../docs/study/paper-long-cell2}
  - {label: l46, file: paper-long-l46.yaml, results: ../docs/study/paper-long-l46}
  - {label: l58, file: paper-long-l58.yaml, results: ../docs/study/paper-long-l58}
  - {label: box8, file: box8.yaml, results: ../docs/study/box8}
  # The paper-box members coarse-grained on other grids (run --set grid.m=M).
  - {label: m80, file: paper-study.yaml, results: ../docs/study/paper-study/grid-m80}
  - {label: m48, file: paper-study.yaml, results: ../docs/study/paper-study/grid-m48}
  - {label: m32, file: paper-study.yaml, results: ../docs/study/paper-study/grid-m32}
extrapolations:
  # L on the grids of cells 1.150, 1.437, 1.916, 2.874, linear in the
  # cell side, to zero.
  - label: cell0
    from:
      - {label: m80, cell_side: 1.1498}
      - {label: paper, cell_side: 1.4372}
      - {label: m48, cell_side: 1.9163}
      - {label: m32, cell_side: 2.8744}
baseline: paper
estimators: [l_v, l_v_norm, l_vm, l_rho_k]
# The four questions of issue #40, one number each. The asymptote is
# read under a model (α_eff = α∞ + b / L, a constant offset to the length)
# from this box alone: the larger boxes (box8-study.yaml) test the model.
questions:
  - {ask: "(a) the paper's window", estimator: l_v, window: paper}
  - {ask: "(b) the late window", estimator: l_v, window: late}
  - {ask: "(c) the asymptote under a model, from this box", estimator: l_v, window: tail, model: asymptote}
  - {ask: "(c') the last window's exponent", estimator: l_v, window: last}
  - {ask: "(d) the density field", estimator: l_rho_k, window: late}
windows:
  - {name: paper, from: 10.0, to: 300.0}
  - {name: late, from: 251.0, to: 1000.0}
  - {name: last, from: 1000.0, to: 3000.0}
  - {name: tail, from: 251.0, to: 3000.0}
systematics:
  - {what: "initial state, relaxation and step together (earlier study -> the paper's protocol)", a: earlier, b: paper}
  - {what: "step (n_c 24, dt_max 0.002 -> n_c 12, dt_max 0.004)", a: earlier, b: nc12}
  - {what: "cell side (1.44 -> 2.88, grid 64 -> 32)", a: earlier, b: cell2}
  - {what: "box (L = 46 -> 92)", a: l46, b: earlier}
  - {what: "box (L = 58 -> 92)", a: l58, b: earlier}
  # box8 ran at md 0.5's step (n_c 12): its control in the paper's box is nc12.
  - {what: "box (L = 92 -> 184)", a: nc12, b: box8}
  - {what: "cell side (1.44 -> 1.15)", a: paper, b: m80}
  - {what: "cell side (1.44 -> 0, extrapolated linearly from 4 grids)", a: paper, b: cell0}
