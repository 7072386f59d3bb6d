"""recede from Python: a DC motor and the inverted pendulum, plotted with matplotlib.

Run after `pip install ./python matplotlib` from the repository root:

    python python/examples/tutorial.py [OUT_DIR]

It writes dc_motor.png and pendulum.png to OUT_DIR (default: the current
directory) and prints what it did.
"""

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")  # files, no window
import matplotlib.pyplot as plt
import numpy as np

import recede

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)

# --- 1. DC motor: constrained linear MPC ------------------------------------
# x = [angle (rad), speed (rad/s), current (A)], u = voltage, y = [angle, speed].
motor = recede.LinearModel(
    a=[[0.0, 1.0, 0.0], [0.0, -10.0, 1.0], [0.0, -0.02, -2.0]],
    b=[[0.0], [0.0], [2.0]],
    c=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
)
ts = 0.05
mpc = recede.LinearMpc(
    motor.zoh(ts),  # the controller predicts with the ZOH model
    horizon=40,
    q=[100.0, 0.0],  # track the angle
    r=[0.01],
    constraints=dict(u_min=[-10.0], u_max=[10.0], y_min=[-np.inf, -0.8], y_max=[np.inf, 0.8], soft=True),
)
# The plant is the continuous model, advanced exactly between samples.
run = recede.simulate(motor, mpc, x0=[0.0, 0.0, 0.0], reference=lambda t: [1.0 if t >= 0.5 else 0.0, 0.0], duration=5.0)
print(f"DC motor: angle at 5 s = {run['x'][-1, 0]:.4f} rad, max |V| = {np.abs(run['u']).max():.2f} V")

fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
ax[0].plot(run["t"], run["x"][:, 0], label="angle")
ax[0].plot(run["t"], run["reference"][:, 0], "--", label="reference")
ax[0].set_ylabel("rad")
ax[0].legend()
ax[1].plot(run["t"], run["x"][:, 1])
ax[1].axhline(0.8, color="k", lw=0.5)
ax[1].set_ylabel("speed (rad/s)")
ax[2].step(run["t"], run["u"][:, 0], where="post")
ax[2].set_ylabel("voltage (V)")
ax[2].set_xlabel("t (s)")
fig.suptitle("DC motor: linear MPC, |V| <= 10, |speed| <= 0.8 (soft)")
fig.savefig(out / "dc_motor.png", dpi=100)

# --- 2. Inverted pendulum: linear MPC of the nonlinear plant --------------
pendulum = recede.Model.pendulum()  # Appendix A, Table A.1 parameters
linear = pendulum.linearize([0.0] * 4, [0.0]).zoh(0.1)
print("open-loop poles of the linearised pendulum:", np.round(linear.poles(), 3))
lmpc = recede.LinearMpc(linear, horizon=40, q=[1.0] * 4, r=[1.0])
x0 = [0.0, 0.0, np.radians(30.0), 0.0]
lin_run = recede.simulate(pendulum, lmpc, x0, [0.0] * 4, 10.0, max_step=0.01)
print("closed-loop poles (A - B K):", np.round(recede.poles(linear.a - linear.b @ lmpc.state_feedback()), 3))

# Nonlinear MPC with the model itself from 30 degrees. The thesis's
# real-time iteration (max_iterations=1: one linearisation about the shifted
# plan) linearises about a nominal in which the pendulum falls, and from 30
# degrees it does not catch it; Gauss-Newton iterations (max_iterations=10)
# do. theta is not wrapped here (angle_outputs): with a wrapped angle the
# upright at 360 degrees is as good as at 0, and going over the top is the
# cheaper plan from 30 degrees.
nmpc = recede.NonlinearMpc(
    pendulum, dt=0.1, horizon=20, q=[1.0, 1.0, 100.0, 1.0], r=[1.0], integrator="pc4", max_iterations=10
)
nl_run = recede.simulate(pendulum, nmpc, x0, [0.0] * 4, 10.0, max_step=0.01)

fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
for r, name in [(lin_run, "linear MPC"), (nl_run, "nonlinear MPC")]:
    ax[0].plot(r["t"], np.degrees(r["x"][:, 2]), label=name)
    ax[1].step(r["t"], r["u"][:, 0], where="post", label=name)
ax[0].set_ylabel("theta (deg)")
ax[0].legend()
ax[1].set_ylabel("force (lbf)")
ax[1].set_xlabel("t (s)")
fig.suptitle("Inverted pendulum from 30 deg")
fig.savefig(out / "pendulum.png", dpi=100)
print(f"wrote {out / 'dc_motor.png'} and {out / 'pendulum.png'}")
