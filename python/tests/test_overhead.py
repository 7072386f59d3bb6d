"""The Python-over-Rust overhead of one control step (measured, printed).

No timed assertion (timings on a shared machine are noise): the test checks
that both loops compute the same control and writes the measurement to
stdout and to $RECEDE_OVERHEAD_JSON when set. The two loops are interleaved
over several rounds and the medians compared, as timing under load asks.
"""

import json
import os
import statistics
import time

import numpy as np

import recede


def test_overhead_of_one_linear_step(capsys):
    motor = recede.LinearModel(
        [[0.0, 1.0, 0.0], [0.0, -10.0, 1.0], [0.0, -0.02, -2.0]],
        [[0.0], [0.0], [2.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    ).zoh(0.05)
    results = {}
    for label, kw in {
        "unconstrained": {},
        "constrained": dict(constraints=dict(u_min=[-10.0], u_max=[10.0])),
    }.items():
        mpc = recede.LinearMpc(motor, horizon=40, q=[100.0, 0.0], r=[0.01], **kw)
        x = np.array([0.0, 0.0, 0.0])
        r = np.array([1.0, 0.0])
        u = mpc.control(x, r).copy()
        n = 2000
        py, rs = [], []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                mpc.control(x, r)
            py.append((time.perf_counter() - t0) / n)
            rs.append(recede.time_control(mpc, x, r, n))
        # The same problem solved again, warm-started from the previous
        # solution: equal to round-off (a warm-started active set may take
        # a different sequence of rotations), not bit for bit.
        np.testing.assert_allclose(mpc.control(x, r), u, rtol=0, atol=1e-12)
        py_med, rs_med = statistics.median(py), statistics.median(rs)
        results[label] = dict(
            python_us=py_med * 1e6, rust_us=rs_med * 1e6, overhead_us=(py_med - rs_med) * 1e6
        )
    with capsys.disabled():
        for k, v in results.items():
            print(
                f"\n{k}: Python {v['python_us']:.2f} us/step, Rust {v['rust_us']:.2f} us/step, "
                f"overhead {v['overhead_us']:.2f} us/step"
            )
    if os.environ.get("RECEDE_OVERHEAD_JSON"):
        with open(os.environ["RECEDE_OVERHEAD_JSON"], "w") as f:
            json.dump(results, f, indent=1)
    assert all(v["python_us"] > 0 and v["rust_us"] > 0 for v in results.values())
