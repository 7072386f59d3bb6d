"""Reference values for crates/recede/tests/estimate_kalman.rs.

Steady-state Kalman filter of x(k+1) = A x + B u + G w, y = C x + v,
cov(w) = Qn, cov(v) = Rn, for three models: the plant below, the plant
augmented with an integrating input disturbance, and the plant augmented
with integrating output disturbances on both outputs.

P solves the filter DARE (scipy.linalg.solve_discrete_are on the dual
(A', C', G Qn G', Rn)); M = P C' (C P C' + Rn)^-1 is the innovation gain
(MATLAB dlqe's M), L = A M the predictor gain (python-control dlqe's L,
checked against it below), Z = (I - M C) P the a-posteriori covariance.

Run: /work/venv/bin/python crates/recede/tests/reference/kalman_dlqe.py
(numpy 2, scipy 1.17.1, python-control 0.10.2 produced the stored values).
"""
import numpy as np
import scipy.linalg as sla
import control

A = np.array([[1.12, 0.1, 0.0], [-0.05, 0.95, 0.1], [0.0, 0.0, 0.9]])
B = np.array([[0.0], [0.05], [0.1]])
C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
G = np.array([[0.1, 0.0], [0.0, 0.2], [0.05, 0.1]])
Qn = np.array([[1.0, 0.2], [0.2, 0.5]])
Rn = np.array([[0.01, 0.002], [0.002, 0.02]])
QD_INPUT = 1e-3
QD_OUTPUT = 1e-3


def kalman(a, g, c, qn, rn):
    p = sla.solve_discrete_are(a.T, c.T, g @ qn @ g.T, rn)
    s = c @ p @ c.T + rn
    m = p @ c.T @ np.linalg.inv(s)
    l = a @ m
    z = (np.eye(a.shape[0]) - m @ c) @ p
    lc, pc, _ = control.dlqe(a, g, c, qn, rn)
    assert np.allclose(np.asarray(lc), l, rtol=1e-12, atol=1e-12), (lc, l)
    assert np.allclose(np.asarray(pc), p, rtol=1e-12, atol=1e-12)
    res = a @ p @ a.T - p - a @ p @ c.T @ np.linalg.inv(s) @ c @ p @ a.T + g @ qn @ g.T
    assert np.abs(res).max() < 1e-13, res
    return p, m, l, z


def rust(name, x):
    rows = ", ".join("&[" + ", ".join(repr(float(v)) for v in row) + "]" for row in np.atleast_2d(x))
    print(f"const {name}: &[&[f64]] = &[{rows}];")


def blockdiag(a, b):
    return sla.block_diag(a, b)


cases = {}
cases["PLANT"] = (A, G, C, Qn, Rn)
# Input disturbance: x+ = A x + B (u + d), d+ = d + w_d.
Ai = np.block([[A, B], [np.zeros((1, 3)), np.eye(1)]])
Gi = blockdiag(G, np.eye(1))
Ci = np.hstack([C, np.zeros((2, 1))])
cases["INPUT"] = (Ai, Gi, Ci, blockdiag(Qn, QD_INPUT * np.eye(1)), Rn)
# Output disturbance: y = C x + d, d+ = d + w_d (two outputs).
Ao = blockdiag(A, np.eye(2))
Go = blockdiag(G, np.eye(2))
Co = np.hstack([C, np.eye(2)])
cases["OUTPUT"] = (Ao, Go, Co, blockdiag(Qn, QD_OUTPUT * np.eye(2)), Rn)

for key, (a, g, c, qn, rn) in cases.items():
    p, m, l, z = kalman(a, g, c, qn, rn)
    print(f"// {key}")
    rust(f"{key}_P", p)
    rust(f"{key}_M", m)
    rust(f"{key}_L", l)
    rust(f"{key}_Z", z)
