"""Reference optima of the CSTR MPC problem of issue 18, discretised exactly
as recede's NonlinearMpc does it (crates/recede-sim/tests/cstr_mpc.rs):

  x = [CA, T], u = Tc; Ts = 0.05 min; l = m = 40; prediction by classical RK4
  with 10 substeps per sample, u held over the sample;
  y(i) = x(i), i = 0..l-1 (y(0) = x(k), the measured state);
  J = sum_i (y(i) - yref)' Q (y(i) - yref) + sum_i S (u(i) - u(i-1))^2,
  Q = diag(0, 1), R = 0, S = 0.1, u(-1) = the previous control;
  250 <= u(i) <= 350, |u(i) - u(i-1)| <= 5 (u(-1) included).

The first-step problem: x(k) = the low steady state at Tc = 300 K,
yref = the middle (unstable) steady state, u(-1) = 300.
Solved by IPOPT (casadi, exact derivatives, tol 1e-10) and cross-checked by
scipy SLSQP with the casadi gradient. Then the closed loop under the IPOPT
controller (plant by scipy solve_ivp, rtol 1e-11) for 80 samples: the peak
temperature.

Run: /work/venv/bin/python crates/recede-sim/tests/reference/cstr_mpc.py
"""
import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize, fsolve

q, V, CAf, Tf = 100.0, 100.0, 1.0, 350.0
rho, Cp, dH, ER, k0, UA = 1000.0, 0.239, -5e4, 8750.0, 7.2e10, 5e4
TS, L, SUB = 0.05, 40, 10
QW = np.array([0.0, 1.0])
SW = 0.1
UMIN, UMAX, DU = 250.0, 350.0, 5.0


def f(x, u):
    r = k0 * ca.exp(-ER / x[1]) * x[0]
    return ca.vertcat(
        q / V * (CAf - x[0]) - r,
        q / V * (Tf - x[1]) + (-dH) / (rho * Cp) * r + UA / (V * rho * Cp) * (u - x[1]),
    )


def f_np(t, x, u):
    r = k0 * np.exp(-ER / x[1]) * x[0]
    return [
        q / V * (CAf - x[0]) - r,
        q / V * (Tf - x[1]) + (-dH) / (rho * Cp) * r + UA / (V * rho * Cp) * (u - x[1]),
    ]


def rk4(x, u):
    h = TS / SUB
    for _ in range(SUB):
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


U = ca.MX.sym("U", L)
X0 = ca.MX.sym("X0", 2)
YR = ca.MX.sym("YR", 2)
UP = ca.MX.sym("UP", 1)
J = 0
x = X0
for i in range(L):
    e = x - YR
    J += QW[0] * e[0] ** 2 + QW[1] * e[1] ** 2
    du = U[i] - (UP if i == 0 else U[i - 1])
    J += SW * du ** 2
    if i + 1 < L:
        x = rk4(x, U[i])
g = ca.vertcat(U[0] - UP, U[1:] - U[:-1])
cost = ca.Function("cost", [U, X0, YR, UP], [J])
grad = ca.Function("grad", [U, X0, YR, UP], [ca.gradient(J, U)])
P = ca.vertcat(X0, YR, UP)
nlp = {"x": U, "p": P, "f": J, "g": g}
solver = ca.nlpsol("s", "ipopt", nlp, {
    "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-9, "ipopt.print_level": 0,
    "print_time": False, "ipopt.max_iter": 3000, "ipopt.sb": "yes",
})


def solve(x0, yref, up, u_init):
    r = solver(x0=u_init, p=np.concatenate([x0, yref, [up]]),
               lbx=UMIN, ubx=UMAX, lbg=-DU, ubg=DU)
    st = solver.stats()
    assert st["success"], st["return_status"]
    solve.iterations = st["iter_count"]
    return np.array(r["x"]).ravel(), float(r["f"])


def ss(tc, guess):
    return fsolve(lambda z: f_np(0, z, tc), guess, xtol=1e-13)


low = ss(300.0, [0.9, 320.0])
mid = ss(300.0, [0.5, 350.0])
print(f"low = [{low[0]!r}, {low[1]!r}]")
print(f"mid = [{mid[0]!r}, {mid[1]!r}]")

u_ip, j_ip = solve(low, mid, 300.0, np.full(L, 300.0))
print(f"IPOPT first-step cost = {j_ip!r} ({solve.iterations} iterations)")
print("IPOPT first-step plan =", ", ".join(repr(v) for v in u_ip))

# SLSQP cross-check (same problem, casadi's exact gradient).
x0a, ya = low, mid
fun = lambda u: float(cost(u, x0a, ya, 300.0))
jac = lambda u: np.array(grad(u, x0a, ya, 300.0)).ravel()
A = np.zeros((L, L))
A[0, 0] = 1.0
for i in range(1, L):
    A[i, i], A[i, i - 1] = 1.0, -1.0
b0 = np.zeros(L)
b0[0] = 300.0
cons = [
    {"type": "ineq", "fun": lambda u: DU - (A @ u - b0), "jac": lambda u: -A},
    {"type": "ineq", "fun": lambda u: DU + (A @ u - b0), "jac": lambda u: A},
]
res = minimize(fun, np.full(L, 300.0), jac=jac, bounds=[(UMIN, UMAX)] * L,
               constraints=cons, method="SLSQP", options={"ftol": 1e-15, "maxiter": 1000})
print(f"SLSQP first-step cost = {res.fun!r} ({res.message}, {res.nit} iterations); "
      f"relative difference to IPOPT {abs(res.fun - j_ip) / j_ip:.2e}; "
      f"max plan difference {np.max(np.abs(res.x - u_ip)):.2e}")

# Closed loop under the IPOPT controller: 80 samples (4 min).
xk, up, plan = low.copy(), 300.0, np.full(L, 300.0)
peak, temps, ctrls = xk[1], [xk[1]], []
for k in range(80):
    plan, _ = solve(xk, mid, up, np.concatenate([plan[1:], plan[-1:]]))
    u0 = plan[0]
    sol = solve_ivp(f_np, (0, TS), xk, args=(u0,), rtol=1e-11, atol=1e-12, method="LSODA")
    xk = sol.y[:, -1]
    up = u0
    peak = max(peak, xk[1])
    temps.append(xk[1])
    ctrls.append(u0)
print(f"closed-loop peak temperature = {peak!r} K; final state {xk}")
print("closed-loop T every 10 samples:", [round(t, 3) for t in temps[::10]])
print("closed-loop Tc first 10:", [round(u, 3) for u in ctrls[:10]])
