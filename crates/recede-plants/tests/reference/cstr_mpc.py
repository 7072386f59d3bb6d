"""Reference optimum and closed loop of the CSTR MPC problem of issue 18,
discretised exactly as recede's NonlinearMpc does it (the Rust side is
crates/recede-plants/tests/cstr_mpc.rs):

  x = [CA, T] (mol/L, K), u = Tc (K); Ts = 0.05 min; l = m = 40;
  prediction by classical RK4 with SUB substeps per sample, u held over the
  sample; y(i) = x(i), i = 0..l-1 (y(0) = x(k), the measured state);
  J = sum_i (y(i) - yref)' Q (y(i) - yref) + sum_i S (u(i) - u(i-1))^2,
  Q = diag(0, 1), R = 0, S = 0.1, u(-1) = the previous control;
  250 <= u(i) <= 350, |u(i) - u(i-1)| <= 5 (u(-1) included).

The first-step problem: x(k) = the low steady state at Tc = 300 K,
yref = the middle (unstable) steady state, u(-1) = 300.

Solved by scipy SLSQP with the exact gradient (tangent-linear RK4 with the
analytic Jacobian of f, written here independently of recede), from several
starting plans; the best is kept and checked by trust-constr. Then the closed
loop under the SLSQP controller (plant by scipy solve_ivp, LSODA,
rtol 1e-11) for NCL samples: the peak temperature.

Run: python3 -m venv /work/venv && /work/venv/bin/pip install numpy scipy &&
     /work/venv/bin/python crates/recede-plants/tests/reference/cstr_mpc.py
"""
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize, fsolve, LinearConstraint, Bounds

q, V, CAf, Tf = 100.0, 100.0, 1.0, 350.0
rho, Cp, dH, ER, k0, UA = 1000.0, 0.239, -5e4, 8750.0, 7.2e10, 5e4
DIL, HEAT, COOL = q / V, -dH / (rho * Cp), UA / (V * rho * Cp)
TS, L, SUB = 0.05, 40, 10
QW = np.array([0.0, 1.0])
SW = 0.1
UMIN, UMAX, DU = 250.0, 350.0, 5.0
NCL = 60


def f(x, u):
    r = k0 * np.exp(-ER / x[1]) * x[0]
    return np.array([DIL * (CAf - x[0]) - r,
                     DIL * (Tf - x[1]) + HEAT * r + COOL * (u - x[1])])


def fx(x):
    k = k0 * np.exp(-ER / x[1])
    dk = k * ER / x[1] ** 2
    return np.array([[-DIL - k, -dk * x[0]],
                     [HEAT * k, -DIL + HEAT * dk * x[0] - COOL]])


FU = np.array([0.0, COOL])


def step(x, u):
    """One RK4 substep and its Jacobians d/dx (2x2), d/du (2)."""
    h = TS / SUB
    k1 = f(x, u); a1 = fx(x)
    x2 = x + 0.5 * h * k1
    k2 = f(x2, u); a2 = fx(x2)
    x3 = x + 0.5 * h * k2
    k3 = f(x3, u); a3 = fx(x3)
    x4 = x + h * k3
    k4 = f(x4, u); a4 = fx(x4)
    I = np.eye(2)
    # tangents of the stages
    d1x, d1u = a1, FU
    d2x = a2 @ (I + 0.5 * h * d1x); d2u = a2 @ (0.5 * h * d1u) + FU
    d3x = a3 @ (I + 0.5 * h * d2x); d3u = a3 @ (0.5 * h * d2u) + FU
    d4x = a4 @ (I + h * d3x); d4u = a4 @ (h * d3u) + FU
    xn = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    jx = I + h / 6.0 * (d1x + 2 * d2x + 2 * d3x + d4x)
    ju = h / 6.0 * (d1u + 2 * d2u + 2 * d3u + d4u)
    return xn, jx, ju


def cost_grad(U, x0, yref, up):
    x = np.array(x0, float)
    S = np.zeros((2, L))  # dx(i)/dU
    J, g = 0.0, np.zeros(L)
    for i in range(L):
        e = x - yref
        J += QW @ (e * e)
        g += 2.0 * (QW * e) @ S
        du = U[i] - (up if i == 0 else U[i - 1])
        J += SW * du * du
        g[i] += 2.0 * SW * du
        if i > 0:
            g[i - 1] -= 2.0 * SW * du
        if i + 1 < L:
            for _ in range(SUB):
                x, jx, ju = step(x, U[i])
                S = jx @ S
                S[:, i] += ju
    return J, g


A = np.zeros((L, L))
A[0, 0] = 1.0
for i in range(1, L):
    A[i, i], A[i, i - 1] = 1.0, -1.0


def solve(x0, yref, up, starts):
    b0 = np.zeros(L)
    b0[0] = up
    cons = [
        {"type": "ineq", "fun": lambda u: DU - (A @ u - b0), "jac": lambda u: -A},
        {"type": "ineq", "fun": lambda u: DU + (A @ u - b0), "jac": lambda u: A},
    ]
    best = None
    for s in starts:
        res = minimize(cost_grad, s, args=(x0, yref, up), jac=True,
                       bounds=[(UMIN, UMAX)] * L, constraints=cons, method="SLSQP",
                       options={"ftol": 1e-16, "maxiter": 2000})
        if best is None or res.fun < best.fun:
            best = res
    return best


def ss(tc, guess):
    return fsolve(lambda z: f(z, tc), guess, xtol=1e-13)


low = ss(300.0, [0.9, 320.0])
mid = ss(300.0, [0.5, 350.0])
print(f"low = [{low[0]!r}, {low[1]!r}]")
print(f"mid = [{mid[0]!r}, {mid[1]!r}]")

# Gradient check against central differences (step 1e-4 K).
U0 = 300.0 + 3.0 * np.sin(np.arange(L))
J0, g0 = cost_grad(U0, low, mid, 300.0)
gd = np.array([(cost_grad(U0 + 1e-4 * np.eye(L)[i], low, mid, 300.0)[0]
                - cost_grad(U0 - 1e-4 * np.eye(L)[i], low, mid, 300.0)[0]) / 2e-4
               for i in range(L)])
print(f"gradient check: max |g - g_fd| / max |g| = {np.max(np.abs(g0 - gd)) / np.max(np.abs(g0)):.2e}")

ramp = np.clip(300.0 + DU * np.arange(1, L + 1), UMIN, UMAX)
starts = [np.full(L, 300.0), ramp, np.clip(300.0 - DU * np.arange(1, L + 1), UMIN, UMAX)]
res = solve(low, mid, 300.0, starts)
print(f"SLSQP first-step cost = {res.fun!r} ({res.message}, {res.nit} iterations)")
print("SLSQP first-step plan =", ", ".join(repr(v) for v in res.x))

# Cross-check by trust-constr from the SLSQP plan and from the constant plan.
b0 = np.zeros(L); b0[0] = 300.0
lc = LinearConstraint(A, b0 - DU, b0 + DU)
for s, name in [(res.x, "SLSQP plan"), (np.full(L, 300.0), "constant 300")]:
    tc = minimize(lambda u: cost_grad(u, low, mid, 300.0), s, jac=True, method="trust-constr",
                  bounds=Bounds(UMIN, UMAX), constraints=[lc],
                  options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})
    print(f"trust-constr from {name}: cost = {tc.fun!r} ({tc.status}, {tc.nit} iterations); "
          f"relative difference to SLSQP {(tc.fun - res.fun) / res.fun:.2e}")

# Closed loop under the SLSQP controller.
xk, up, plan = low.copy(), 300.0, res.x.copy()
peak, temps, ctrls = xk[1], [xk[1]], []
for k in range(NCL):
    if k > 0:
        shifted = np.concatenate([plan[1:], plan[-1:]])
        plan = solve(xk, mid, up, [shifted]).x
    u0 = plan[0]
    sol = solve_ivp(lambda t, x: f(x, u0), (0, TS), xk, rtol=1e-11, atol=1e-12, method="LSODA")
    xk = sol.y[:, -1]
    up = u0
    peak = max(peak, xk[1])
    temps.append(xk[1])
    ctrls.append(u0)
print(f"closed-loop peak temperature = {peak!r} K; final state {xk}")
print("closed-loop T every 5 samples:", [round(t, 3) for t in temps[::5]])
print("closed-loop Tc first 10:", [round(u, 3) for u in ctrls[:10]])
