#!/usr/bin/env python3
"""Compare the `values` of two `results.json` files of `recede reproduce`.

Usage: compare_results.py OLD/results.json NEW/results.json [--rtol 1e-12]

Every number of every experiment's `values` must agree to `rtol` relative
(absolute for values below 1). Keys that hold measured wall-clock times
(solve-time means and maxima in seconds, `*_time*`, `wall`, jitter and
overrun counts) and the `realtime` experiment (a wall-clock loop) are reported
but not compared: they change from run to run. Exit status 1 on any difference.
"""
import json
import math
import re
import sys

TIMED = re.compile(
    r"(wall_time|speedup|jitter|overruns|_mean_ms$|_max_ms$|solve_s$|^compute_|"
    r"^(builtin|clarabel|osqp)[a-z_]*_mean_s$|^(mean|max|p99|p999)_s$|"
    r"^(basis|no_basis)_(mean|max)_s$)"
)
# Experiments whose values are measurements of a wall-clock loop as a whole.
WALL_CLOCK = {"realtime"}


def walk(a, b, path, rtol, diffs, skipped):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            p = f"{path}.{k}"
            if k not in a or k not in b:
                diffs.append(f"{p}: present in only one file")
                continue
            if TIMED.search(k):
                skipped.append(p)
                continue
            walk(a[k], b[k], p, rtol, diffs, skipped)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diffs.append(f"{path}: lengths {len(a)} vs {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", rtol, diffs, skipped)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
            return
        scale = max(1.0, abs(a), abs(b))
        if abs(a - b) > rtol * scale:
            diffs.append(f"{path}: {a!r} vs {b!r} (rel {abs(a - b) / scale:.3g})")
    elif a != b:
        diffs.append(f"{path}: {a!r} vs {b!r}")


def main():
    args = sys.argv[1:]
    rtol = 1e-12
    if "--rtol" in args:
        i = args.index("--rtol")
        rtol = float(args[i + 1])
        del args[i : i + 2]
    if len(args) != 2:
        print(__doc__)
        return 2
    old = json.load(open(args[0]))["experiments"]
    new = json.load(open(args[1]))["experiments"]
    diffs, skipped = [], []
    for eid in sorted(set(old) | set(new)):
        if eid not in old or eid not in new:
            diffs.append(f"{eid}: present in only one file")
            continue
        if eid in WALL_CLOCK:
            skipped.append(f"{eid} (wall-clock loop)")
            continue
        walk(old[eid].get("values"), new[eid].get("values"), eid, rtol, diffs, skipped)
    print(f"{len(old)} / {len(new)} experiments; {len(skipped)} timed keys not compared")
    for s in skipped:
        print(f"  timed: {s}")
    for d in diffs:
        print(f"DIFF {d}")
    print("identical to rtol" if not diffs else f"{len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
