"""Python results equal the Rust results.

The reference values are the CLI's: `recede run` writes every float of the
run in Rust's shortest round-trip form (crates/recede-sim/src/output.rs), so
its CSV holds the Rust doubles exactly. Tolerance 1e-12 (absolute, on
signals of order 1 to 10): the Python path calls the same Rust code, so the
only admissible differences are none at all; 1e-12 is the issue's bound.
"""

import csv
import subprocess

import numpy as np
import pytest

import recede
from conftest import SCENARIOS

TOL = 1e-12


def cli_run(recede_bin, scenario, out):
    subprocess.run(
        [str(recede_bin), "run", str(scenario), "--out", str(out)],
        check=True,
        capture_output=True,
        text=True,
    )
    name = scenario.stem
    with open(out / f"{name}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def column(rows, name):
    return np.array([float(r[name]) for r in rows])


def assert_same(python, rust, what):
    assert python.shape == rust.shape, what
    err = np.max(np.abs(python - rust))
    assert err <= TOL, f"{what}: max |python - rust| = {err:.3e}"


@pytest.mark.parametrize("name", ["dc-motor", "pendulum-linear", "pendulum-swingup"])
def test_run_scenario_equals_the_cli(recede_bin, tmp_path, name):
    scenario = SCENARIOS / f"{name}.toml"
    rows = cli_run(recede_bin, scenario, tmp_path)
    py = recede.run_scenario(scenario)
    assert_same(py["t"], column(rows, "t"), "t")
    for i, s in enumerate(py["state_names"]):
        assert_same(py["x"][:, i], column(rows, s), s)
    for i, s in enumerate(py["input_names"]):
        assert_same(py["u"][:, i], column(rows, s), s)


def test_dc_motor_built_in_python_equals_the_cli(recede_bin, tmp_path):
    """The scenario's plant, controller and reference made from Python objects."""
    rows = cli_run(recede_bin, SCENARIOS / "dc-motor.toml", tmp_path)
    motor = recede.LinearModel(
        [[0.0, 1.0, 0.0], [0.0, -10.0, 1.0], [0.0, -0.02, -2.0]],
        [[0.0], [0.0], [2.0]],
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    )
    mpc = recede.LinearMpc(
        motor.zoh(0.05),
        horizon=40,
        control_horizon=40,
        q=[100.0, 0.0],
        r=[0.01],
        constraints=dict(u_min=[-10.0], u_max=[10.0], y_min=[-np.inf, -0.8], y_max=[np.inf, 0.8], soft=True),
    )
    run = recede.simulate(
        motor, mpc, [0.0, 0.0, 0.0], lambda t: [1.0, 0.0] if t >= 0.5 else [0.0, 0.0], 5.0
    )
    for i, s in enumerate(["theta", "omega", "i"]):
        assert_same(run["x"][:, i], column(rows, s), s)
    assert_same(run["u"][:, 0], column(rows, "V"), "V")
    assert np.max(np.abs(run["u"])) <= 10.0 + 1e-9


def test_pendulum_built_in_python_equals_the_cli(recede_bin, tmp_path):
    rows = cli_run(recede_bin, SCENARIOS / "pendulum-linear.toml", tmp_path)
    pendulum = recede.Model.pendulum()
    lin = pendulum.linearize([0.0] * 4, [0.0]).zoh(0.1)
    mpc = recede.LinearMpc(lin, horizon=40, q=[1.0] * 4, r=[1.0])
    x0 = [0.0, 0.0, 0.5235987755982988, 0.0]
    run = recede.simulate(pendulum, mpc, x0, [0.0] * 4, 10.0, max_step=0.1 / 10)
    names = [k for k in rows[0].keys() if k != "t"]
    for i in range(4):
        assert_same(run["x"][:, i], column(rows, names[i]), names[i])


def test_a_python_model_gives_the_rust_models_nonlinear_mpc():
    """Nonlinear MPC of the pendulum with the model as a Python callable
    (wrapping the Rust model) equals nonlinear MPC of the Rust model: the
    callback path changes nothing but the speed."""
    native = recede.Model.pendulum()
    calls = []

    def f(x, u, t):
        calls.append(1)
        return native.rhs(x, u, t)

    py_model = recede.Model.python(f, nx=4, nu=1)
    settings = dict(dt=0.1, horizon=20, q=[1.0, 1.0, 100.0, 1.0], r=[1.0], angle_outputs=[2], integrator="rk4")
    a = recede.NonlinearMpc(native, **settings)
    b = recede.NonlinearMpc(py_model, **settings)
    x = np.array([0.0, 0.0, np.pi, 0.0])
    for _ in range(3):
        ua = a.control(x, [0.0] * 4)
        ub = b.control(x, [0.0] * 4)
        assert np.max(np.abs(ua - ub)) <= TOL
        assert np.max(np.abs(a.predicted - b.predicted)) <= TOL
        x = x + 0.1 * native.rhs(x, ua[:1])
    assert len(calls) > 0
