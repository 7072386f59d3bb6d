"""Type stubs of recede._native (the PyO3 module re-exported by ``recede``)."""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
Path = Union[str, "PathLike[str]"]
Vector = npt.NDArray[np.float64]
Matrix = npt.NDArray[np.float64]

class RecedeError(ValueError):
    """An error of the recede library; the message is the library's."""

class LinearModel:
    """x' = A x + B u, y = C x + D u; continuous, or discrete with ``dt``."""

    def __init__(
        self,
        a: ArrayLike,
        b: ArrayLike,
        c: Optional[ArrayLike] = None,
        d: Optional[ArrayLike] = None,
        dt: Optional[float] = None,
    ) -> None: ...
    def zoh(self, dt: float) -> "LinearModel":
        """Zero-order-hold discretisation at sample time ``dt``."""
    def euler(self, dt: float) -> "LinearModel":
        """Forward-Euler discretisation at sample time ``dt``."""
    def poles(self) -> npt.NDArray[np.complex128]:
        """Eigenvalues of A."""
    @property
    def a(self) -> Matrix: ...
    @property
    def b(self) -> Matrix: ...
    @property
    def c(self) -> Matrix: ...
    @property
    def d(self) -> Matrix: ...
    @property
    def dt(self) -> Optional[float]: ...
    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def ny(self) -> int: ...

class Model:
    """A nonlinear model dx/dt = f(x, u, t), y = g(x, u, t)."""

    @staticmethod
    def pendulum(**params: float) -> "Model":
        """The inverted pendulum on a cart (Appendix A); keywords override Table A.1."""
    @staticmethod
    def helicopter(**params: float) -> "Model":
        """The Quanser 3DOF helicopter (docs/models.md §2)."""
    @staticmethod
    def parafoil(**params: float) -> "Model":
        """The parafoil in calm air (docs/models.md §3)."""
    @staticmethod
    def ode(
        states: Sequence[str],
        rhs: Sequence[str],
        inputs: Sequence[str] = ...,
        params: Dict[str, float] = ...,
        outputs: Optional[Sequence[str]] = None,
    ) -> "Model":
        """A model from expressions, as ``kind = "ode"`` in scenario files."""
    @staticmethod
    def state_space(model: LinearModel) -> "Model":
        """A continuous linear model as a nonlinear one."""
    @staticmethod
    def python(
        f: Callable[[Vector, Vector, float], ArrayLike],
        nx: int,
        nu: int,
        ny: Optional[int] = None,
        g: Optional[Callable[[Vector, Vector, float], ArrayLike]] = None,
    ) -> "Model":
        """A model written in Python. Every evaluation takes the GIL and
        converts arrays (microseconds, against tens of nanoseconds in Rust);
        nonlinear MPC then predicts on one thread."""
    def rhs(self, x: ArrayLike, u: ArrayLike, t: float = 0.0) -> Vector: ...
    def output(self, x: ArrayLike, u: ArrayLike, t: float = 0.0) -> Vector: ...
    def linearize(self, x: ArrayLike, u: ArrayLike, t: float = 0.0) -> LinearModel:
        """Continuous linearisation by numerical Jacobians."""
    def analytic_linear(self) -> LinearModel:
        """Pendulum upright (A.17), helicopter hover, parafoil yaw rate."""
    @property
    def kind(self) -> str: ...
    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def ny(self) -> int: ...

class LinearMpc:
    """Linear MPC of a discrete LinearModel.

    Keywords: horizon (required), control_horizon, q, r, s, q_terminal
    (a scalar, a diagonal or a matrix), applied, constraints (dict with
    u_min, u_max, du_min, du_max, y_min, y_max, soft, backend), basis (dict
    with kind, counts, orthonormalize), prestabilize (nu x nx).
    """

    def __init__(self, model: LinearModel, **settings: Any) -> None: ...
    def control(
        self,
        x: ArrayLike,
        reference: ArrayLike,
        disturbance: Optional[ArrayLike] = None,
        t: float = 0.0,
    ) -> Vector:
        """One control step: the N·nu controls to apply."""
    def reset(self) -> None: ...
    def gain(self) -> Matrix: ...
    def k0(self) -> Matrix: ...
    def state_feedback(self) -> Matrix: ...
    @property
    def plan(self) -> Vector: ...
    @property
    def predicted(self) -> Vector: ...
    @property
    def stats(self) -> Dict[str, Any]: ...
    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def ny(self) -> int: ...
    @property
    def horizon(self) -> int: ...
    @property
    def dt(self) -> float: ...

class NonlinearMpc:
    """Nonlinear MPC of a Model by numerical linearisation.

    Keywords: dt and horizon (required), control_horizon, q, r, s,
    q_terminal, applied, constraints, basis, integrator ("euler", "rk4",
    "pc4", ...), substeps, perturbation, sensitivity ("forward", "central"),
    angle_outputs, max_iterations, step_tolerance, parallel.
    """

    def __init__(self, model: Model, **settings: Any) -> None: ...
    def control(
        self,
        x: ArrayLike,
        reference: ArrayLike,
        disturbance: Optional[ArrayLike] = None,
        t: float = 0.0,
    ) -> Vector:
        """One control step (GIL released)."""
    def reset(self) -> None: ...
    @property
    def plan(self) -> Vector: ...
    @property
    def predicted(self) -> Vector: ...
    @property
    def stats(self) -> Dict[str, Any]: ...
    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def ny(self) -> int: ...
    @property
    def horizon(self) -> int: ...
    @property
    def dt(self) -> float: ...

def simulate(
    plant: Union[LinearModel, Model],
    controller: Union[LinearMpc, NonlinearMpc],
    x0: ArrayLike,
    reference: Union[ArrayLike, Callable[[float], ArrayLike]],
    duration: float,
    max_step: Optional[float] = None,
) -> Dict[str, Any]:
    """Closed loop; returns t, x, y, outputs, u, reference, solve_time,
    iterations (arrays, one row per sample), failures, interrupted."""

def poles(a: ArrayLike) -> npt.NDArray[np.complex128]: ...
def dlqr(a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike) -> Tuple[Matrix, Matrix]:
    """Discrete LQR, MATLAB convention: (K, P), u = -K x."""
def lqr(a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike) -> Tuple[Matrix, Matrix]:
    """Continuous LQR, MATLAB convention: (K, P), u = -K x."""
def margins(model: LinearModel, k: ArrayLike) -> Dict[str, Any]:
    """Gain/phase margins of u = -K x on a single-input discrete model."""
def run_scenario(path: Path) -> Dict[str, Any]:
    """Runs a scenario file as ``recede run`` does; returns the signals
    (``t``, ``x``, ``u``, ...) and ``state_names``, ``input_names``,
    ``output_names``: the CSV column names of ``recede run``."""
def check_scenario(path: Path) -> List[Tuple[str, str]]: ...
def study_size(path: Path) -> int: ...
def drop_study(path: Path, out: Optional[Path] = None, threads: Optional[int] = None) -> List[Dict[str, Any]]:
    """A whole drop study; the summary rows (and the outputs with ``out``)."""
def drop_shard(path: Path, index: int, count: int, threads: Optional[int] = None) -> str:
    """Shard ``index`` of ``count`` (1-based); its JSON text."""
def merge_shards(shards: Sequence[str], out: Optional[Path] = None, base: Optional[Path] = None) -> List[Dict[str, Any]]:
    """Merges all shards' JSON texts; the summary rows of the whole study."""
def experiment_ids() -> List[str]: ...
def reproduce(out: Path, only: Sequence[str] = ...) -> List[str]:
    """Runs the thesis experiments and writes the report to ``out``."""
def time_control(controller: LinearMpc, x: ArrayLike, reference: ArrayLike, n: int) -> float:
    """Mean wall time (s) of one LinearMpc step run n times inside Rust."""
