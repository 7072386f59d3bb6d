"""Bad arguments raise clear exceptions with the library's messages."""

import numpy as np
import pytest

import recede

MOTOR = recede.LinearModel(
    [[0.0, 1.0, 0.0], [0.0, -10.0, 1.0], [0.0, -0.02, -2.0]],
    [[0.0], [0.0], [2.0]],
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
)


def test_recede_error_is_a_value_error():
    assert issubclass(recede.RecedeError, ValueError)


def test_a_misspelt_setting_names_the_known_ones():
    with pytest.raises(recede.RecedeError, match=r"unknown field `horizn`.*horizon"):
        recede.LinearMpc(MOTOR.zoh(0.05), horizn=40)


def test_a_missing_horizon_is_named():
    with pytest.raises(recede.RecedeError, match="missing field `horizon`"):
        recede.LinearMpc(MOTOR.zoh(0.05), q=[1.0, 1.0])


def test_a_setting_of_the_other_controller_is_refused():
    with pytest.raises(recede.RecedeError, match="`integrator` is not a setting of LinearMpc"):
        recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, integrator="rk4")
    with pytest.raises(recede.RecedeError, match="the sample time `dt` is required"):
        recede.NonlinearMpc(recede.Model.pendulum(), horizon=10)


def test_a_continuous_model_is_refused_by_linear_mpc():
    with pytest.raises(recede.RecedeError, match="(?i)discrete|continuous"):
        recede.LinearMpc(MOTOR, horizon=10)


def test_wrong_shapes_are_named():
    with pytest.raises(recede.RecedeError, match=r"(?i)dimension|rows|columns|x"):
        recede.LinearModel(np.eye(3), np.ones((2, 1)))
    mpc = recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, q=[1.0, 1.0], r=[1.0])
    with pytest.raises(recede.RecedeError, match=r"(?i)state"):
        mpc.control([0.0, 0.0], [0.0, 0.0])
    with pytest.raises(recede.RecedeError, match=r"(?i)weight|q|dimension"):
        recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, q=[1.0, 1.0, 1.0])


def test_non_finite_states_are_refused():
    mpc = recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, q=[1.0, 1.0], r=[1.0])
    with pytest.raises(recede.RecedeError, match=r"(?i)finite|nan"):
        mpc.control([np.nan, 0.0, 0.0], [0.0, 0.0])


def test_bad_constraints_and_basis_are_named():
    with pytest.raises(recede.RecedeError, match=r"unknown field `umax`"):
        recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, constraints=dict(umax=[1.0]))
    with pytest.raises(recede.RecedeError, match=r"(?i)basis|kind|variant"):
        recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, basis=dict(kind="wavelet", counts=3))


def test_unknown_model_parameters_are_named():
    with pytest.raises(recede.RecedeError, match=r"unknown parameter `mass`.*expected one of"):
        recede.Model.pendulum(mass=1.0)


def test_an_exception_in_a_python_model_is_the_cause():
    def f(x, u, t):
        raise ZeroDivisionError("model blew up")

    m = recede.Model.python(f, nx=2, nu=1)
    with pytest.raises(ZeroDivisionError, match="model blew up"):
        m.rhs([0.0, 0.0], [0.0])
    mpc = recede.NonlinearMpc(m, dt=0.1, horizon=5, q=[1.0, 1.0], r=[1.0])
    with pytest.raises(Exception) as info:
        mpc.control([0.0, 0.0], [0.0, 0.0])
    chain = [info.value, info.value.__cause__]
    assert any(isinstance(e, ZeroDivisionError) for e in chain), chain


def test_a_python_model_returning_the_wrong_length_is_named():
    m = recede.Model.python(lambda x, u, t: [0.0], nx=2, nu=1)
    with pytest.raises(ValueError, match="returned 1 values, expected 2"):
        m.rhs([0.0, 0.0], [0.0])


def test_non_numbers_in_settings_are_type_errors():
    with pytest.raises(TypeError, match="is not a number"):
        recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, q=object())


def test_bad_files_and_shards_are_named(tmp_path, small_study):
    missing = tmp_path / "nope.toml"
    with pytest.raises(recede.RecedeError, match="nope.toml"):
        recede.run_scenario(missing)
    with pytest.raises(recede.RecedeError, match=r"shard 5/4: need 1 <= i <= N"):
        recede.drop_shard(small_study, 5, 4)
    with pytest.raises(recede.RecedeError, match=r"missing shard\(s\) 2/2 of 2"):
        recede.merge_shards([recede.drop_shard(small_study, 1, 2)])
    with pytest.raises(recede.RecedeError, match="not a drop-study shard"):
        recede.merge_shards(["{}"])
    with pytest.raises(recede.RecedeError, match="unknown experiment|unknown"):
        recede.reproduce(tmp_path / "r", only=["no-such-figure"])


def test_simulate_refuses_other_objects():
    mpc = recede.LinearMpc(MOTOR.zoh(0.05), horizon=10, q=[1.0, 1.0], r=[1.0])
    with pytest.raises(TypeError, match="plant must be"):
        recede.simulate(object(), mpc, [0.0] * 3, [0.0, 0.0], 1.0)
    with pytest.raises(TypeError, match="controller must be"):
        recede.simulate(MOTOR, object(), [0.0] * 3, [0.0, 0.0], 1.0)
