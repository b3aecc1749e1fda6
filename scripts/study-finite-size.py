#!/usr/bin/env python3
"""The finite-size figure of docs/study/STUDY.md: the same protocol in boxes
of several sides, from their committed per-run lengths.

    scripts/study-finite-size.py OUT.png docs/study/paper-long-l46 docs/study/paper-long-l58 docs/study/paper-long [docs/study/box8 ...]

Panels: (a) the paper's L_v against t, ensemble mean with standard errors,
and t^(1/3) for the eye; (b) the effective exponent d ln L_v / d ln t of
successive snapshots against t; (c) the same against L_v / L: where a box's
curve leaves the others at the same L_v / L, the box limits the growth.
Writes OUT.png and OUT.svg. Needs pyarrow, numpy and matplotlib; every point
is computed from the files.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow.parquet as pq


def series(folder, est="l_v", mu=0.1):
    d = pq.read_table(folder / "lengths.parquet").to_pydict()
    box = d["box_l"][0]
    idx = [k for k in range(len(d["t"])) if d["mu"][k] == mu and d["t"][k] >= 10]
    ts = sorted({d["t"][k] for k in idx})
    seeds = sorted({d["seed"][k] for k in idx})
    runs = np.array(
        [[next(d[est][k] for k in idx if d["seed"][k] == s and d["t"][k] == t) for t in ts] for s in seeds],
        dtype=float,
    )
    return np.array(ts), runs, box


def main():
    out = Path(sys.argv[1])
    folders = [Path(f) for f in sys.argv[2:]]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    data = [series(f) for f in folders]
    for f, (t, runs, box) in zip(folders, data):
        n = len(runs)
        mean = runs.mean(axis=0)
        err = runs.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros_like(mean)
        label = f"L = {box:.0f}, {f.name} ({n} run{'s' if n > 1 else ''})"
        line = ax[0].errorbar(t, mean, yerr=err, marker="o", ms=3, capsize=2, label=label)
        colour = line[0].get_color()
        # Successive snapshots of the geometric mean over runs, with the
        # run-to-run error of each local slope.
        lr = np.log(runs)
        slopes = np.diff(lr, axis=1) / np.diff(np.log(t))
        s_mean = slopes.mean(axis=0)
        s_err = slopes.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros_like(s_mean)
        t_mid = np.sqrt(t[1:] * t[:-1])
        l_mid = np.exp(0.5 * (lr[:, 1:] + lr[:, :-1]).mean(axis=0))
        ax[1].errorbar(t_mid, s_mean, yerr=s_err, marker="o", ms=3, capsize=2, color=colour, label=label)
        ax[2].errorbar(l_mid / box, s_mean, yerr=s_err, marker="o", ms=3, capsize=2, color=colour, label=label)
    # t^(1/3) through the largest box's mean at its snapshot nearest t = 158
    # (where its late window starts in STUDY.md).
    t, runs, _ = max(data, key=lambda d: d[2])
    k = int(np.argmin(abs(np.log(t / 158))))
    tt = np.array([10, 3000.0])
    ax[0].plot(tt, runs.mean(axis=0)[k] * (tt / t[k]) ** (1 / 3), "k--", lw=1, label="∝ t^(1/3)")
    ax[0].set(xscale="log", yscale="log", xlabel="t  [R1 √(m/T0)]", ylabel="L_v  [R1]", title="(a) L_v (C = 1/2)")
    for a in ax[1:]:
        a.axhline(1 / 3, color="k", ls="--", lw=1)
        a.axhline(0, color="grey", lw=0.5)
        a.set_ylabel("d ln L_v / d ln t")
    ax[1].set(xscale="log", xlabel="t  [R1 √(m/T0)]", title="(b) effective exponent against t")
    ax[2].set(xlabel="L_v / L (box side)", title="(c) effective exponent against L_v / L")
    ax[1].set_ylim(-0.2, 1.3)
    ax[2].set_ylim(-0.2, 1.3)
    for a in ax:
        a.legend(fontsize=9)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    fig.savefig(out.with_suffix(".svg"))
    print(f"wrote {out} and {out.with_suffix('.svg')}")


if __name__ == "__main__":
    main()
