"""Reference gain of scenarios/dc-motor-lqr.toml, computed without recede.

DC motor (J = 0.01 kg m^2, b = 0.1 N m s, K = 0.01 N m/A = V s/rad, R = 1 Ohm,
L = 0.5 H), states [theta, omega, i], input V, outputs [theta, omega].
ZOH at Ts = 0.05 s (scipy.signal.cont2discrete), Q = C' diag(100, 0) C,
R = 0.01; the infinite-horizon gain K = (R + B'PB)^-1 B'PA with P from
scipy.linalg.solve_discrete_are.  Run: /work/venv/bin/python dc_motor_dlqr.py
"""
import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.signal import cont2discrete

J, b, K, R, L = 0.01, 0.1, 0.01, 1.0, 0.5
A = np.array([[0, 1, 0], [0, -b / J, K / J], [0, -K / L, -R / L]])
B = np.array([[0], [0], [1 / L]])
C = np.array([[1.0, 0, 0], [0, 1.0, 0]])
ad, bd, _, _, _ = cont2discrete((A, B, C, np.zeros((2, 1))), 0.05, method="zoh")
Q = C.T @ np.diag([100.0, 0.0]) @ C
Rw = np.array([[0.01]])
P = solve_discrete_are(ad, bd, Q, Rw)
Kd = np.linalg.solve(Rw + bd.T @ P @ bd, bd.T @ P @ ad)
np.set_printoptions(precision=17)
print("K =", repr(Kd.ravel().tolist()))
print("eig(A - B K) =", np.abs(np.linalg.eigvals(ad - bd @ Kd)))
