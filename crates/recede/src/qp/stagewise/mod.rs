//! A structure-exploiting QP solver for the MPC problem in stagewise form
//! (states kept as variables), cost `O(l (nx + nu)^3)` per iteration instead
//! of the `O(l^3)` of building and solving the condensed QP.
//!
//! [`StagewiseProblem`] describes the problem stage by stage (time-varying
//! `A_k`, `B_k`, offsets, per-stage limits, soft output limits, move
//! blocking after `m` controls); [`StagewiseSolver`] solves it by a
//! primal-dual interior-point method whose Newton step is a Riccati
//! recursion (Mehrotra predictor-corrector, one Cholesky factorisation per
//! stage and iteration, after HPIPM: G. Frison and M. Diehl, "HPIPM: a
//! high-performance quadratic programming framework for model predictive
//! control", IFAC 2020).
//!
//! **Stage layout.** Stage `k` has the variable `w_k = [u_k; x_k; p_k]`
//! with `p_k = u_{k-1}` carried in the state when the move penalty, a move
//! limit or move blocking needs it. `x_0` and `u_{-1}` are data, so stage 0
//! has only `u_0`; stages `k >= m` have no input (`u_k = p_k`, held), which
//! is the move blocking of `Lambda` (3.13) and makes the move penalty a
//! stage cost `(u_k - p_k)' S (u_k - p_k)`.
//!
//! **Warm start.** Interior-point methods warm-start poorly: an iterate near
//! the previous active set has small slacks and multipliers and the method
//! stalls there. The solver warm-starts the *primal* only: the input plan
//! (by default the previous solution, shifted by the caller with
//! [`StagewiseSolver::shift_warm_start`]) with the states simulated from it,
//! so the dynamics hold; the slacks are then pushed at least
//! [`RiccatiSettings::init`] from their bounds and the multipliers set to
//! `init / slack` (a cold, centred dual start).
//!
//! **Status.** A solve returns [`crate::qp::QpStatus`]: `Solved` when the
//! scaled residuals and the complementarity are below the tolerance;
//! `Infeasible` only with a Farkas certificate from the diverging
//! multipliers (see the solver's source); `MaxIterations` at the iteration
//! cap; `NumericalError` for a breakdown (an input block that is not
//! positive definite, a stalled step without a certificate, or a residual
//! stuck at the round-off floor above the tolerance: 8 iterations at the
//! centring floor without halving it).

mod ipm;
mod kernels;
mod mpc;
mod ocp;

pub use ipm::{RiccatiInfo, RiccatiSettings, MAX_COND_BLOCK};
pub use mpc::{
    StageBounds, StagewiseInfo, StagewiseProblem, StagewiseSolver, MAX_HORIZON, PROBE_FROM_HORIZON,
    PROBE_STAGES,
};
