#!/usr/bin/env python3
"""Time DAQP on a recorded QP sequence (mpc-qp-sequence/v1 or v2), interleaved
with `recede bench qp` on the same file, and print one table.

    /work/venv/bin/python crates/recede/benches/peers/daqp_seq.py FILE \
        --recede target/release/recede --repeat 20 --rounds 3

Each round runs `recede bench qp --problems FILE --backend builtin --repeat R
--json` and then R DAQP passes over the same sequence (a fresh
`daqp.Model` per pass, the QPs in order, so DAQP warm-starts from the
previous working set as recede does). A QP's time is its median over the
passes, as in `recede bench qp`; the table shows the median over the rounds
of each statistic (median, p99, max over the QPs).

DAQP's time is its own `solve_time` (C timer around the solve, no Python),
plus, with `--with-update`, the time of `Model.update` measured from Python
(the LDP transform of the new f and bounds; this includes Python overhead).
Needs numpy and daqp (`pip install daqp`). Not run by `cargo test`.
"""
import argparse
import json
import math
import subprocess
import time

import daqp
import numpy as np

INF = 1e30  # DAQP treats |bound| >= 1e30 as infinite


def load(path):
    with open(path) as fh:
        seq = json.load(fh)
    n = seq["H"]["cols"]
    H = np.array(seq["H"]["data"], dtype=float).reshape(seq["H"]["rows"], n)
    m = seq["A"]["rows"]
    A = np.array(seq["A"]["data"], dtype=float).reshape(m, seq["A"]["cols"]) if m else np.zeros((0, n))
    qps = []
    for q in seq["qps"]:
        def arr(v, fill):
            return np.array([fill if b is None else b for b in v], dtype=float)
        bu = np.concatenate([arr(q["ub"], INF), arr(q["A_upper"], INF)])
        bl = np.concatenate([arr(q["lb"], -INF), arr(q["A_lower"], -INF)])
        qps.append((np.array(q["f"], dtype=float), bu, bl))
    return H, A, qps


def quantile(sorted_v, q):
    rank = math.ceil(q * len(sorted_v))
    return sorted_v[min(max(rank, 1), len(sorted_v)) - 1]


def daqp_pass(H, A, qps, with_update):
    times, iters, flags, xs = [], [], [], []
    model = daqp.Model()
    f0, bu0, bl0 = qps[0]
    model.setup(H, f0, A, bu0, bl0, np.zeros(len(bu0), dtype=np.intc))
    for k, (f, bu, bl) in enumerate(qps):
        t_up = 0.0
        if k > 0:
            t0 = time.perf_counter()
            model.update(f=f, bupper=bu, blower=bl)
            t_up = time.perf_counter() - t0
        x, _fval, flag, info = model.solve()
        times.append(info["solve_time"] + (t_up if with_update else 0.0))
        iters.append(info["iterations"])
        flags.append(flag)
        xs.append(np.array(x))
    return times, iters, flags, xs


def stats(per_qp):
    s = sorted(per_qp)
    return quantile(s, 0.5) * 1e6, quantile(s, 0.99) * 1e6, s[-1] * 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--recede", default="target/release/recede")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--with-update", action="store_true")
    ap.add_argument("--extra", nargs="*", default=[], help="extra args for recede bench qp")
    a = ap.parse_args()
    H, A, qps = load(a.file)
    rec, dq = [], []
    info = {}
    for _ in range(a.rounds):
        out = subprocess.run(
            [a.recede, "bench", "qp", "--problems", a.file, "--backend", "builtin",
             "--repeat", str(a.repeat), "--json", *a.extra],
            check=True, capture_output=True, text=True).stdout
        r = json.loads(out)
        b = r["backends"][0]
        rec.append((b["median_us"], b["p99_us"], b["max_us"]))
        info["recede_iters"] = (b["iterations_median"], b["iterations_max"])
        info["recede_fail"] = b["failures"]
        per = [[] for _ in qps]
        for _p in range(a.repeat):
            t, it, fl, xs = daqp_pass(H, A, qps, a.with_update)
            for k, v in enumerate(t):
                per[k].append(v)
        dq.append(stats([sorted(v)[len(v) // 2] for v in per]))
        info["daqp_iters"] = (sorted(it)[len(it) // 2], max(it), sum(it))
        info["daqp_fail"] = sum(1 for f in fl if f < 1)
    med = lambda rows, i: sorted(r[i] for r in rows)[len(rows) // 2]
    print(f"{a.file}: {len(qps)} QPs, n = {H.shape[0]}, m = {A.shape[0]}, "
          f"{a.repeat} passes x {a.rounds} interleaved rounds (median over rounds), us")
    print(f"{'solver':10} {'median':>9} {'p99':>9} {'max':>9}")
    for name, rows in [("recede", rec), ("daqp", dq)]:
        print(f"{name:10} {med(rows,0):9.3f} {med(rows,1):9.3f} {med(rows,2):9.3f}")
    print(f"{'ratio':10} {med(rec,0)/med(dq,0):9.2f} {med(rec,1)/med(dq,1):9.2f} {med(rec,2)/med(dq,2):9.2f}")
    print(f"iterations: recede median/max {info['recede_iters']}, failures {info['recede_fail']}; "
          f"daqp median/max/total {info['daqp_iters']}, failures {info['daqp_fail']}")


if __name__ == "__main__":
    main()
