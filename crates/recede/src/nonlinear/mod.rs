//! Nonlinear MPC (in progress).
