"""Independent checks against python-control and numpy."""

import control
import numpy as np

import recede

# The DC motor of scenarios/dc-motor.toml at Ts = 0.05 s.
A = [[0.0, 1.0, 0.0], [0.0, -10.0, 1.0], [0.0, -0.02, -2.0]]
B = [[0.0], [0.0], [2.0]]
C = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]


def test_the_unconstrained_gain_at_a_long_horizon_is_dlqr():
    """MPC with Q on y = C x and R on u over l = m steps is the
    finite-horizon LQR with state weight C'QC; as l grows its first move
    converges to the infinite-horizon dlqr gain (python-control: an
    independent implementation). At l = 300 the tail of the Riccati
    recursion has converged far below the 1e-6 tolerance (slowest closed-loop
    pole of the motor under this LQR has modulus ~0.93, 0.93^300 ~ 1e-9)."""
    d = recede.LinearModel(A, B, C).zoh(0.05)
    q, r = np.diag([100.0, 1.0]), np.array([[0.01]])
    mpc = recede.LinearMpc(d, horizon=300, q=[100.0, 1.0], r=[0.01])
    k_mpc = mpc.state_feedback()
    c = np.array(C)
    k_lqr, _, _ = control.dlqr(d.a, d.b, c.T @ q @ c, r)
    rel = np.max(np.abs(k_mpc - k_lqr)) / np.max(np.abs(k_lqr))
    assert rel < 1e-6, f"relative gain difference {rel:.2e}"
    # recede's own dlqr agrees with python-control to rounding (1e-9
    # relative: two Riccati solvers, different algorithms).
    k_own, p_own = recede.dlqr(d.a, d.b, c.T @ q @ c, r)
    assert np.max(np.abs(k_own - k_lqr)) / np.max(np.abs(k_lqr)) < 1e-9
    # The closed loop of the MPC gain is stable with the margins recede reports.
    m = recede.margins(d, k_mpc)
    assert m["closed_loop_stable"]
    assert m["gain_margin_db"] > 0.0


def test_poles_are_the_eigenvalues_and_zoh_maps_them():
    """poles(A) against numpy's eigvals (LAPACK), 1e-12; the ZOH model's
    poles are exp(s Ts) (analytic), 1e-12."""
    want = np.sort_complex(np.linalg.eigvals(np.array(A)))
    got = np.sort_complex(recede.poles(A))
    assert np.max(np.abs(got - want)) < 1e-12
    d = recede.LinearModel(A, B, C).zoh(0.05)
    assert np.max(np.abs(np.sort_complex(d.poles()) - np.sort_complex(np.exp(want * 0.05)))) < 1e-12


def test_lqr_matches_python_control():
    k, p = recede.lqr(A, B, np.eye(3), [[1.0]])
    k2, p2, _ = control.lqr(np.array(A), np.array(B), np.eye(3), np.eye(1))
    assert np.max(np.abs(k - k2)) < 1e-8 * np.max(np.abs(k2))
    assert np.max(np.abs(p - p2)) < 1e-8 * np.max(np.abs(p2))


def test_pendulum_analytic_linearisation_matches_the_numerical_one():
    """A.17 against numerical Jacobians of the nonlinear model: finite
    differences are accurate to ~1e-6 of the entries."""
    p = recede.Model.pendulum()
    a, n = p.analytic_linear(), p.linearize([0.0] * 4, [0.0])
    assert np.max(np.abs(a.a - n.a)) < 1e-5 * np.max(np.abs(a.a))
    assert np.max(np.abs(a.b - n.b)) < 1e-5 * np.max(np.abs(a.b))
