# A study (grancool study): what the time step and exact collisions do to
# the growth exponent, on the eight initial states shared by dt-fixed,
# dt-rule, collisions-exact and collisions-exact-rule (N = 20000,
# mu = 0.1, t_relax 10, to t = 300). Run the four pipelines, then
#   grancool study pipelines/study-collisions.yaml
name: collisions
out: ../docs/study/collisions
pipelines:
  - {label: fixed, file: dt-fixed.yaml}
  - {label: rule, file: dt-rule.yaml}
  - {label: exact, file: collisions-exact.yaml}
  - {label: exact-rule, file: collisions-exact-rule.yaml}
baseline: fixed
windows:
  - {name: configured, from: 10.0, to: 300.0}
  - {name: late, from: 100.0, to: 300.0}
systematics:
  - {what: "adaptive step (stepped contacts)", a: fixed, b: rule}
  - {what: "exact collisions at the fixed step", a: fixed, b: exact}
  - {what: "exact collisions at the adaptive step", a: rule, b: exact-rule}
