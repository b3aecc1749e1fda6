#!/usr/bin/env python3
"""Two-body collisions through every engine mode against an independent ODE
solution (scipy's DOP853, rtol 1e-11): the worst and median relative error
of the outgoing relative velocity per mode, for the cold cases (relative
speed <= 0.2, the late stage's) and the hot ones (1 and 3) apart.

    cargo test -p grancool-md --test exact_engine print_two_body -- --ignored --nocapture \
        | grep '^case' | scripts/two-body-check.py
"""
import sys
from collections import defaultdict

import numpy as np
from scipy.integrate import solve_ivp

R1, R2, V0, M = 1.0, 1.1, 10.0, 1.0


def force(r):
    return 2 * V0 * (R2 - r) * (R2 - R1) / (r - R1) ** 3 if r < R2 else 0.0


def outgoing(mu, d0, u0):
    def rhs(t, y):
        d, u = y[:3], y[3:]
        r = np.linalg.norm(d)
        f = force(r)
        s = np.linalg.norm(u)
        a = 2 * f / M * (d / r - (mu * u / s if s > 0 else 0))
        return np.concatenate([u, a])

    leave = lambda t, y: np.linalg.norm(y[:3]) - R2 - 1e-3
    leave.terminal, leave.direction = True, 1
    # From the entry (exact straight flight), a contact lasts about 0.05.
    y0 = np.concatenate([d0, u0])
    sol = solve_ivp(rhs, (0, 50), y0, method="DOP853", rtol=1e-11, atol=1e-14, events=leave, max_step=1e-3)
    return sol.y[3:, -1]


errs = defaultdict(list)
for line in sys.stdin:
    _, mu, s, b, dx, bimp, mode, ux, uy, uz = line.split()
    mu, s, dx, bimp = float(mu), float(s), float(dx), float(bimp)
    want = outgoing(mu, np.array([dx, bimp, 0.0]), np.array([-s, 0.0, 0.0]))
    got = np.array([float(ux), float(uy), float(uz)])
    phase = "cold" if s <= 0.2 else "hot"
    errs[(mode, phase)].append(np.linalg.norm(got - want) / np.linalg.norm(want))
for (mode, phase), e in errs.items():
    print(f"{mode} {phase}: {len(e)} collisions, worst {max(e):.2e}, median {np.median(e):.2e}")
