#!/usr/bin/env python3
"""Collisions and wall time per decade of t for one md member.

    scripts/study-collisions.py LOG THERMO.parquet [LABEL]

LOG is the member's `grancool run` (or `grancool md`) log with its progress
lines (as `scripts/study-cost.py` reads them; LABEL, such as "mu=0.1 seed=3",
picks a member of a log of several; of the members whose lines start
before t = 1, the one that reaches furthest is taken), THERMO its md entry's thermo.parquet. Prints
a Markdown table per decade (1-10, 10-100, 100-1000, 1000 to the log's
last line): the collisions, the time integral of the thermo's contacts in
flight over the duration of a grazing contact (pi / omega at the shell's
edge of the default model: 0.0497), the mean contacts in flight, the
integration steps (thermo's n_steps), the wall time from the log, and the
wall time per collision and per step.
"""

import importlib.util
import math
import pathlib
import sys

import numpy as np
import pyarrow.parquet as pq

# The duration of a grazing contact: pi / sqrt(2 k / (m / 2)) with
# k = 2 V0 / (r2 - r1)^2 = 2000 and m = 1 (docs/physics.md).
T_C = math.pi / math.sqrt(4000.0)


def cost_module():
    path = pathlib.Path(__file__).with_name("study-cost.py")
    spec = importlib.util.spec_from_file_location("study_cost", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit("usage: scripts/study-collisions.py LOG THERMO.parquet [LABEL]")
    cost = cost_module()
    label = sys.argv[3] if len(sys.argv) == 4 else None
    lines = open(sys.argv[1]).read().splitlines()
    runs = [r for r in cost.members(lines, label) if r[0][1] < 1]
    if not runs:
        sys.exit(f"{sys.argv[1]}: no member whose progress lines start before t = 1")
    run = max(runs, key=lambda r: r[-1][1])
    d = pq.read_table(sys.argv[2], columns=["t", "contacts", "n_steps"]).to_pydict()
    t = np.array(d["t"])
    c = np.array(d["contacts"], dtype=float)
    ns = np.array(d["n_steps"])
    end = run[-1][1]
    print("| t | collisions | contacts in flight (mean) | steps | wall | per collision | per step |")
    print("|---|---|---|---|---|---|---|")
    for a, b in [(1, 10), (10, 100), (100, 1000), (1000, end)]:
        if b <= a:
            continue
        ea, eb = cost.at(run, a), cost.at(run, b) if b < end else run[-1][0]
        m = (t >= a) & (t <= b)
        if ea is None or eb is None or m.sum() < 2:
            continue
        area = np.trapezoid(c[m], t[m])
        coll = area / T_C
        steps = int(ns[m][-1] - ns[m][0])
        wall = eb - ea
        print(
            f"| {a:g}-{b:.0f} | {coll:.3g} | {area / (t[m][-1] - t[m][0]):.0f} | {steps} | {wall:.0f} s "
            f"| {wall / coll * 1e6:.1f} µs | {wall / max(steps, 1) * 1e6:.0f} µs |"
        )


if __name__ == "__main__":
    main()
