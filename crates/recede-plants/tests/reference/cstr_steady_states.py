"""Steady states of the Seborg CSTR (Seborg, Edgar, Mellichamp, Process
Dynamics and Control, exothermic CSTR example) at Tc = 300 K, by
scipy.optimize.fsolve on the full two-state balance (not the 1-D reduction
the Rust code uses), from three initial guesses. Prints the values stored in
crates/recede-plants/tests/cstr.rs.

Run: /work/venv/bin/python crates/recede-plants/tests/reference/cstr_steady_states.py
"""
import numpy as np
from scipy.optimize import fsolve

q, V, CAf, Tf = 100.0, 100.0, 1.0, 350.0
rho, Cp, dH, ER, k0, UA = 1000.0, 0.239, -5e4, 8750.0, 7.2e10, 5e4


def f(x, Tc):
    CA, T = x
    r = k0 * np.exp(-ER / T) * CA
    return [
        q / V * (CAf - CA) - r,
        q / V * (Tf - T) + (-dH) / (rho * Cp) * r + UA / (V * rho * Cp) * (Tc - T),
    ]


def jac(x, Tc):
    CA, T = x
    k = k0 * np.exp(-ER / T)
    dk = k * ER / T**2
    J = -dH / (rho * Cp)
    return np.array([
        [-q / V - k, -dk * CA],
        [J * k, -q / V + J * dk * CA - UA / (V * rho * Cp)],
    ])


for Tc in (300.0, 290.0, 310.0):
    print(f"Tc = {Tc}")
    for guess in ([0.9, 320.0], [0.5, 350.0], [0.02, 390.0]):
        x, info, ier, msg = fsolve(f, guess, args=(Tc,), fprime=jac, xtol=1e-13, full_output=True)
        if np.max(np.abs(f(x, Tc))) > 1e-10:
            print("  no convergence from", guess, msg)
            continue
        ev = np.linalg.eigvals(jac(x, Tc))
        print(f"  CA = {x[0]:.15e}, T = {x[1]:.15e}, residual = {np.max(np.abs(f(x, Tc))):.1e}, "
              f"eigenvalues = {ev}, stable = {bool(np.all(ev.real < 0))}")
