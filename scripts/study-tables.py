#!/usr/bin/env python3
"""The tables of docs/study/TABLES.md (the appendix of STUDY.md), from the committed study files.

    scripts/study-tables.py docs/study/paper-long docs/study/paper-long-cell2
    scripts/study-tables.py --update docs/study/TABLES.md docs/study/paper-long ...

With --update FILE, the output replaces what lies between the lines
`<!-- tables -->` and `<!-- end tables -->` of FILE.

Reads each folder's scaling.parquet, lengths.parquet and lengths_mean.parquet
(written by scripts/study-publish.sh) and prints Markdown: the late-window
exponents per estimator and mu, the effective exponent against 1/L, and the
grid check (each folder NAME against NAME-cell2, the same estimator on two
grids over the window both resolve), the clear window (every estimator and
every μ of the first folder's box and grid over t = 251-1000), and, for each
folder of another box size, the box check against the first (the same
estimators in a smaller or larger box at the same times).
Needs pyarrow and numpy. Every number it prints is computed here or read from
the scaling tables; nothing is typed in.
"""

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

# Velocity-field estimators, as the scaling table names them.
LABELS = {
    "l_v": "L_v (C = 1/2, the paper's)",
    "l_v_norm": "L_v,norm (C/A = 1/2)",
    "l_vm": "L_vm (masked, C = 1/2)",
    "l_vm_norm": "L_vm,norm",
    "l_v_int": "integral of C",
    "l_vm_int": "integral of masked C",
    "l_v_k": "2π/⟨k⟩ of S_v",
    "l_v_zero": "first zero of C",
    "l_vm_zero": "first zero of masked C",
    "l_rho_k": "2π/⟨k⟩ of S_ρ (density)",
}
BOOT = 1000


def rows(folder):
    t = pq.read_table(folder / "scaling.parquet").to_pylist()
    return {(r["mu"], r["quantity"]): r for r in t}


def fmt(v, e=None, d=3):
    if v is None or not np.isfinite(v):
        return "-"
    if e is None or not np.isfinite(e):
        return f"{v:.{d}f}"
    return f"{v:.{d}f} ± {e:.{d}f}"


def late_table(name, sc, cell):
    mus = sorted({mu for mu, _ in sc})
    print(f"| μ | length | α (late window) | t window | L in cells | runs | α at 1/L → 0 |")
    print("|---|---|---|---|---|---|---|")
    for mu in mus:
        for est, label in LABELS.items():
            r = sc.get((mu, f"alpha_late_{est}"))
            if r is None:
                continue
            inf = sc.get((mu, f"alpha_inf_{est}"))
            if r["value"] is None or not np.isfinite(r["value"]):
                print(f"| {mu} | {label} | not computed | - | - | {r['n_runs']} | - |")
                continue
            note = r["note"]
            cells = note.split("(")[1].split(" cells")[0] if "cells" in note else "-"
            w = f"{r['window_lo']:.0f}–{r['window_hi']:.0f}"
            print(
                f"| {mu} | {label} | {fmt(r['value'], r['error'])} | {w} | {cells} | "
                f"{r['n_runs']} | {fmt(inf['value'], inf['error']) if inf else '-'} |"
            )
    print()


def verdicts(sc):
    for (mu, q), r in sorted(sc.items()):
        if q.startswith("verdict_"):
            print(f"- μ = {mu}, {LABELS[q[len('verdict_'):]]}: **{r['method']}**: {r['note']}")
    print()


def effective(folder, sc):
    """Local exponents of the ensemble-mean L over each late window."""
    lm = pq.read_table(folder / "lengths_mean.parquet").to_pydict()
    print("| μ | length | t (midpoint) | L (midpoint) | 1/L | d ln L / d ln t |")
    print("|---|---|---|---|---|---|")
    for (mu, q), r in sorted(sc.items()):
        if not q.startswith("alpha_late_") or q[len("alpha_late_"):] not in ("l_v", "l_v_norm"):
            continue
        est = q[len("alpha_late_"):]
        if r["value"] is None or not np.isfinite(r["value"]):
            continue
        t = np.array(lm["t"])
        m = np.array(lm[f"{est}_mean"], dtype=float)
        keep = (np.array(lm["mu"]) == mu) & (t >= r["window_lo"]) & (t <= r["window_hi"])
        t, m = t[keep], m[keep]
        for k in range(1, len(t)):
            tm, lmid = np.sqrt(t[k] * t[k - 1]), np.sqrt(m[k] * m[k - 1])
            s = np.log(m[k] / m[k - 1]) / np.log(t[k] / t[k - 1])
            print(f"| {mu} | {LABELS[est]} | {tm:.0f} | {lmid:.2f} | {1 / lmid:.3f} | {s:.3f} |")
    print()


def scaling_rows(sc):
    print("| μ | quantity | value | window | method | note |")
    print("|---|---|---|---|---|---|")
    for (mu, q), r in sorted(sc.items()):
        if q in ("collapse_c", "collapse_s", "alpha_collapse", "porod_exponent", "haff_tau", "haff_t_leave"):
            note = r["note"].replace("|", "/")
            print(
                f"| {mu} | {q} | {fmt(r['value'], r['error'])} | {r['window_lo']:g}–{r['window_hi']:g} | "
                f"{r['method']} | {note} |"
            )
    print()


def per_run(folder):
    """{(mu, estimator): (t, [L per run])} from the per-run lengths table."""
    d = pq.read_table(folder / "lengths.parquet").to_pydict()
    out = {}
    for mu in sorted(set(d["mu"])):
        idx = [k for k in range(len(d["t"])) if d["mu"][k] == mu and d["t"][k] > 0]
        seeds = sorted({d["seed"][k] for k in idx})
        ts = sorted({d["t"][k] for k in idx})
        for est in LABELS:
            series = []
            for s in seeds:
                by_t = {d["t"][k]: d[est][k] for k in idx if d["seed"][k] == s}
                series.append([by_t[t] for t in ts])
            out[(mu, est)] = (np.array(ts), np.array(series, dtype=float))
    return out, d["m"][0], d["box_l"][0]


def fit(t, runs, lo, hi, seed=7):
    """α of the mean ln L over runs on t in [lo, hi], with a bootstrap over runs."""
    k = (t >= lo) & (t <= hi)
    x = np.log(t[k])
    y = np.log(runs[:, k])
    a = np.polyfit(x, y.mean(axis=0), 1)[0]
    rng = np.random.default_rng(seed)
    boots = [np.polyfit(x, y[rng.integers(0, len(y), len(y))].mean(axis=0), 1)[0] for _ in range(BOOT)]
    return a, np.std(boots, ddof=1), int(k.sum())


def grid_check(fine, coarse):
    """Each estimator on two grids over the window where both ensemble means
    lie between 3 cells of their own grid and L / 5.5."""
    a, ma, box = per_run(fine)
    b, mb, _ = per_run(coarse)
    ca, cb = box / ma, box / mb
    print(f"| μ | length | common window t | α, {ma}³ (cell {ca:.3f}) | α, {mb}³ (cell {cb:.3f}) | difference in errors |")
    print("|---|---|---|---|---|---|")
    for key in sorted(a):
        if key not in b:
            continue
        mu, est = key
        (t, ra), (_, rb) = a[key], b[key]
        ok = (ra.mean(axis=0) >= 3 * ca) & (rb.mean(axis=0) >= 3 * cb)
        ok &= (ra.mean(axis=0) <= box / 5.5) & (rb.mean(axis=0) <= box / 5.5)
        ok &= t >= 10
        if ok.sum() < 3 or np.isnan(ra[:, ok]).any() or np.isnan(rb[:, ok]).any():
            continue
        lo, hi = t[ok].min(), t[ok].max()
        fa, ea, n = fit(t, ra, lo, hi)
        fb, eb, _ = fit(t, rb, lo, hi)
        z = (fa - fb) / np.hypot(ea, eb)
        print(f"| {mu} | {LABELS[est]} | {lo:.0f}–{hi:.0f} ({n} times) | {fmt(fa, ea)} | {fmt(fb, eb)} | {z:+.1f} |")
    print()


def box_check(small, big, names=("small box", "large box"), spread=None):
    """The same estimators in two boxes at the same times: where the larger
    box's lengths part from the smaller one's is where the smaller box's
    finite size begins. Each box's error is its run-to-run spread over the
    square root of its runs; a larger box of one run has no spread of its
    own and takes the smaller one's, divided by the square root of the
    volume ratio (self-averaging). A smaller box of one run takes the
    run-to-run spread of `spread` (a folder of the same box and grid)."""
    a, ma, box_a = per_run(small)
    b, mb, box_b = per_run(big)
    s_ref = per_run(spread)[0] if spread is not None else {}
    vol = (box_b / box_a) ** 3
    cell = box_a / ma
    print(
        f"L = {box_a:.1f} ({ma}³) against L = {box_b:.1f} ({mb}³), volume ratio {vol:.2f}; "
        f"'parts by' is (big - small) / sqrt(err_small² + err_big²).\n"
    )
    na, nb = names
    print(f"| μ | length | t | L, {na} (runs) | L, {nb} (runs) | parts by | d ln L / d ln t, {na} | {nb} |")
    print("|---|---|---|---|---|---|---|---|")
    summary = []
    for key in sorted(a):
        mu, est = key
        if key not in b or est not in ("l_v", "l_v_norm", "l_v_int", "l_vm"):
            continue
        (ta, ra), (tb, rb) = a[key], b[key]
        common = [t for t in ta if t in set(tb) and t >= 10]
        ia = [list(ta).index(t) for t in common]
        ib = [list(tb).index(t) for t in common]
        if len(common) < 2:
            continue
        ma_, mb_ = ra[:, ia].mean(axis=0), rb[:, ib].mean(axis=0)
        if len(ra) > 1:
            sa = ra[:, ia].std(axis=0, ddof=1)
        elif key in s_ref and set(common) <= set(s_ref[key][0]):
            tr, rr = s_ref[key]
            sa = rr[:, [list(tr).index(t) for t in common]].std(axis=0, ddof=1)
        else:
            sa = np.full(len(common), np.nan)
        ea = sa / np.sqrt(len(ra))
        # The large box's own spread where it has one; else the small box's,
        # shrunk by the volume ratio.
        if len(rb) > 1:
            eb = rb[:, ib].std(axis=0, ddof=1) / np.sqrt(len(rb))
        else:
            eb = sa / np.sqrt(len(rb) * vol)
        for k, t in enumerate(common):
            if est not in ("l_v", "l_v_norm"):
                break
            z = (mb_[k] - ma_[k]) / np.hypot(ea[k], eb[k])
            sl_a = sl_b = ""
            if k > 0:
                r = np.log(t / common[k - 1])
                sl_a = f"{np.log(ma_[k] / ma_[k - 1]) / r:.3f}"
                sl_b = f"{np.log(mb_[k] / mb_[k - 1]) / r:.3f}"
            print(
                f"| {mu} | {LABELS[est]} | {t:.0f} | {fmt(ma_[k], ea[k], 2)} ({len(ra)}) | "
                f"{fmt(mb_[k], eb[k], 2)} ({len(rb)}) | {z:+.1f} | {sl_a} | {sl_b} |"
            )
        # The growth over the window both resolve (3 cells of the small
        # box's grid up to its L / 5.5).
        ok = (ma_ >= 3 * cell) & (ma_ <= box_a / 5.5) & (mb_ >= 3 * cell)
        if ok.sum() >= 3:
            tt = np.array(common)[ok]
            fa, e_a, n = fit(ta, ra, tt.min(), tt.max())
            if len(ra) == 1 and key in s_ref:
                # One run: the bootstrap has nothing to resample; the
                # spread folder's error for one run instead.
                tr, rr = s_ref[key]
                e_a = fit(tr, rr, tt.min(), tt.max())[1] * np.sqrt(len(rr))
            if len(rb) > 1:
                fb, e_b, _ = fit(np.array(common), rb[:, ib], tt.min(), tt.max())
            else:
                fb = np.polyfit(np.log(tt), np.log(rb[:, ib][:, ok]).mean(axis=0), 1)[0]
                e_b = e_a * np.sqrt(len(ra) / (len(rb) * vol))
            summary.append((mu, est, tt.min(), tt.max(), n, fa, e_a, fb, e_b))
    print()
    if summary:
        print(f"| μ | length | window t | α, {na} | α, {nb} | difference in errors |")
        print("|---|---|---|---|---|---|")
        for mu, est, lo, hi, n, fa, e_a, fb, e_b in summary:
            z = (fb - fa) / np.hypot(e_a, e_b)
            print(
                f"| {mu} | {LABELS[est]} | {lo:.0f}–{hi:.0f} ({n} times) | {fmt(fa, e_a)} | "
                f"{fmt(fb, e_b)} | {z:+.1f} |"
            )
        print()


# The window clear of grid and box in the paper's box (STUDY.md, "The
# answer"): from the effective exponent's fall through 1/3 (t ≈ 250) to where
# L_v reaches L / 11 at μ = 0.1 (t ≈ 1000); the smaller boxes start to lower
# the growth from about L / 10.
CLEAR = (251.0, 1000.0)


def clear_window(folders):
    """α per estimator and per μ over the clear window, from the per-run
    lengths of every folder in the paper's box (the first folder's box and
    grid), with the range of each length in cells and in box sides."""
    _, m0, box0 = per_run(folders[0])
    data = {}
    for f in folders:
        pr, m, box = per_run(f)
        if abs(box - box0) > 1e-6 or m != m0:
            continue
        for (mu, est), v in pr.items():
            data.setdefault((mu, est), (v, f.name))
    mus = sorted({mu for mu, _ in data})
    lo, hi = CLEAR
    cell = box0 / m0
    print(
        f"α over t = {lo:.0f}–{hi:.0f} (L = {box0:.2f}, {m0}³ cells of {cell:.4f}); "
        "bootstrap error over runs; the last column compares the two frictions.\n"
    )
    head = " | ".join(f"μ = {mu}: α (runs) | L in cells | L / box" for mu in mus)
    print(f"| length | {head} | difference in errors |")
    print("|---|" + "---|---|---|" * len(mus) + "---|")
    for est, label in LABELS.items():
        cells, fits = [], []
        for mu in mus:
            if (mu, est) not in data:
                cells.append("- | - | -")
                fits.append(None)
                continue
            (t, runs), _ = data[(mu, est)]
            a, e, n = fit(t, runs, lo, hi)
            k = (t >= lo) & (t <= hi)
            mean = runs[:, k].mean(axis=0)
            cells.append(
                f"{fmt(a, e)} ({len(runs)}) | {mean.min() / cell:.1f}..{mean.max() / cell:.1f} | "
                f"≤ {mean.max() / box0:.3f}"
            )
            fits.append((a, e))
        z = "-"
        if len(fits) == 2 and all(fits):
            z = f"{(fits[1][0] - fits[0][0]) / np.hypot(fits[0][1], fits[1][1]):+.1f}"
        print(f"| {label} | {' | '.join(cells)} | {z} |")
    print()


def main():
    args = sys.argv[1:]
    if args[:1] == ["--update"]:
        target = Path(args[1])
        import io
        from contextlib import redirect_stdout

        buf = io.StringIO()
        with redirect_stdout(buf):
            tables([Path(f) for f in args[2:]])
        text = target.read_text()
        head, rest = text.split("<!-- tables -->\n", 1)
        _, tail = rest.split("<!-- end tables -->", 1)
        target.write_text(f"{head}<!-- tables -->\n{buf.getvalue()}<!-- end tables -->{tail}")
        return
    tables([Path(f) for f in args])


def tables(folders):
    for f in folders:
        if not (f / "scaling.parquet").exists():
            continue  # lengths only (a box check from snapshots analysed by hand)
        sc = rows(f)
        lm = pq.read_table(f / "lengths.parquet").to_pydict()
        cell = lm["box_l"][0] / lm["m"][0]
        print(f"### {f.name}: late-window growth exponents ({lm['m'][0]}³ grid, cell {cell:.4f})\n")
        late_table(f.name, sc, cell)
        print(f"Verdicts of the scaling table ({f.name}):\n")
        verdicts(sc)
        print(f"### {f.name}: effective exponent against 1/L\n")
        effective(f, sc)
        print(f"### {f.name}: collapse, Porod tail and cooling (the configured window)\n")
        scaling_rows(sc)
    # Each folder against its twice-the-cell-side twice (NAME-cell2).
    names = {f.name: f for f in folders}
    for f in folders:
        twin = names.get(f"{f.name}-cell2")
        if twin is not None:
            print(f"### Grid check: {f.name} against {twin.name}\n")
            grid_check(f, twin)
    # Each further folder against the first, the smaller box first.
    def side(d):
        return pq.read_table(d / "lengths.parquet").column("box_l")[0].as_py()

    print("### The clear window: every estimator, every μ\n")
    clear_window(folders)
    def grid(d):
        return pq.read_table(d / "lengths.parquet").column("m")[0].as_py()

    def mus(d):
        return set(pq.read_table(d / "lengths.parquet").column("mu").to_pylist())

    for i, f in enumerate(folders[1:], start=1):
        # A folder of another box right after one of the first folder's box
        # and grid (not the first): that one is its control, the same
        # protocol in the first folder's box; checked against it too, with
        # the first folder's run-to-run spread where the control has one run.
        prev = folders[i - 1]
        if (
            i > 1
            and abs(side(f) - side(folders[0])) > 1e-6
            and abs(side(prev) - side(folders[0])) < 1e-6
            and grid(prev) == grid(folders[0])
        ):
            small, big = sorted([prev, f], key=side)
            print(f"### Box check: {small.name} against {big.name} (the same protocol)\n")
            box_check(small, big, spread=folders[0])
        if abs(side(f) - side(folders[0])) < 1e-6:
            # The same box and grid at a friction of the first folder's:
            # another protocol (the step), compared like a box.
            if grid(f) == grid(folders[0]) and mus(f) & mus(folders[0]):
                print(f"### Step check: {folders[0].name} against {f.name}\n")
                box_check(folders[0], f, names=(folders[0].name, f.name))
            continue  # else the same box at another friction or grid: tables above
        small, big = sorted([folders[0], f], key=side)
        print(f"### Box check: {small.name} against {big.name}\n")
        box_check(small, big)


if __name__ == "__main__":
    main()
