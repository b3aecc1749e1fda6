# As study-paper.yaml at mu = 0.15 (the paper's second friction): the
# paper-box study's committed members at mu = 0.15 beside the earlier
# study's mu = 0.15 ensembles (its cell-side pair), and the members on the
# other grids extrapolated to zero cell side.
#   grancool study pipelines/study-paper-mu015.yaml
name: paper-mu015
out: ../docs/study/paper-mu015
mu: 0.15
pipelines:
  - {label: paper, file: paper-study.yaml, results: ../docs/study/paper-study/members}
  - {label: earlier, file: paper-long-mu015.yaml, results: ../docs/study/paper-long-mu015}
  - {label: cell2, file: paper-long-mu015-cell2.yaml, results: ../docs/study/paper-long-mu015-cell2}
  - {label: m80, file: paper-study.yaml, results: ../docs/study/paper-study/grid-m80}
  - {label: m48, file: paper-study.yaml, results: ../docs/study/paper-study/grid-m48}
  - {label: m32, file: paper-study.yaml, results: ../docs/study/paper-study/grid-m32}
extrapolations:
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
  - {what: "cell side (1.44 -> 2.88, grid 64 -> 32)", a: earlier, b: cell2}
  - {what: "cell side (1.44 -> 1.15)", a: paper, b: m80}
  - {what: "cell side (1.44 -> 0, extrapolated linearly from 4 grids)", a: paper, b: cell0}
