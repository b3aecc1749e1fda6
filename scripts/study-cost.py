#!/usr/bin/env python3
"""Wall time per decade of t of the md members in a `grancool run` log.

    scripts/study-cost.py LOG

Reads the progress lines ("progress: md of LABEL: P % (STEP of TOTAL),
t = T, ... elapsed E, ...") that a run writes when stderr is a file, one a
member a minute, and prints a Markdown table: for each member, the wall
seconds from its first line to t = 0, 1, 10, 100, 1000 and its last line,
interpolated linearly in wall time between lines; members resumed after
t = 0 get one line, the wall seconds from their first line to their last. Members whose lines carry
the same label (two at once under an older grancool) are told apart by their
step counts, which grow along each member's own run; members with their
own labels (`md of mu=0.1 seed=3`) are told apart by those first.
"""

import re
import sys

LINE = re.compile(
    r"progress: md of (?P<label>[^:]+): [\d.]+ % \((?P<step>\d+) of (?P<total>\d+)\), "
    r"t = (?P<t>-?[\d.]+),.* elapsed (?P<el>[\dhms]+)"
)


def seconds(s):
    total, num = 0, ""
    for ch in s:
        if ch.isdigit():
            num += ch
        else:
            total += int(num) * {"h": 3600, "m": 60, "s": 1}[ch]
            num = ""
    return total


def members(lines, label=None):
    """Sequences of (elapsed, t, step), each with steps growing: by label
    first, then, within a label, by the steps; `label` keeps only its own."""
    runs = {}
    for m in (LINE.match(l) for l in lines):
        if not m or (label is not None and m["label"] != label):
            continue
        p = (seconds(m["el"]), float(m["t"]), int(m["step"]))
        mine = runs.setdefault(m["label"], [])
        # The member whose last step is the largest one still below this.
        fits = [r for r in mine if r[-1][2] < p[2] and r[-1][0] <= p[0]]
        if fits:
            max(fits, key=lambda r: r[-1][2]).append(p)
        else:
            mine.append([p])
    return [r for mine in runs.values() for r in mine if len(r) > 3]


def at(run, t):
    for (e0, t0, _), (e1, t1, _) in zip(run, run[1:]):
        if t0 <= t <= t1 and t1 > t0:
            return e0 + (e1 - e0) * (t - t0) / (t1 - t0)
    return None


def main():
    lines = open(sys.argv[1]).read().splitlines()
    marks = [0, 1, 10, 100, 1000]
    print("| member (by its steps) | t range of its lines | to t = 0 | 0-1 | 1-10 | 10-100 | 100-1000 | 1000-end | whole |")
    print("|---|---|---|---|---|---|---|---|---|")
    resumed = []
    for k, run in enumerate(members(lines)):
        # A member resumed from a checkpoint counts its time from the resume.
        if run[0][1] > 0:
            resumed.append(run)
            continue
        e = [at(run, t) for t in marks]
        first, last = run[0], run[-1]
        cells = [f"{e[0] - first[0]:.0f}" if e[0] is not None else "-"]
        for a, b in zip(e, e[1:]):
            cells.append(f"{b - a:.0f}" if a is not None and b is not None else "-")
        cells.append(f"{last[0] - e[-1]:.0f} (to t = {last[1]:.0f})" if e[-1] is not None else "-")
        print(
            f"| {k + 1} | {first[1]:.2f}..{last[1]:.0f} | " + " | ".join(cells)
            + f" | {last[0] - first[0]:.0f} |"
        )
    if resumed:
        print(f"\n{len(resumed)} sequences of lines from members resumed after t = 0, from the resume:")
        for run in resumed:
            first, last = run[0], run[-1]
            print(f"- t = {first[1]:.0f} to {last[1]:.0f}: {last[0] - first[0]:.0f} s")


if __name__ == "__main__":
    main()
