//! The simulation: plant (docs/microgrid.md "Plant"), disturbances (eqs. 5–8), controller, fixed-step
//! ode3 with per-stage limiters, switching logic, cost J (eq. 9) and blow-up detection.
//!
//! Realizations are simulated in *lanes*: the state is `[[f64; L]; NMAX]`, one column per noise
//! realization. The realizations of one evaluation share the controller, the schedules and every
//! constant, and differ only in their noise, so every operation is the same across lanes and the
//! lane loops compile to SIMD. Each lane performs exactly the floating-point operations of a
//! single-lane run in the same order, so a lane's result is bit-identical to `simulate` with its
//! seed.
//!
//! The inner loop allocates nothing: all state is in fixed-size arrays sized for the largest
//! controller (`NMAX`), with only the first `n` slots integrated.
//!
//! Files: `slots` (the state layout), `limiter`, `model` (the precomputed [`Model`]),
//! `equilibrium` (the closed-form start), `rhs` (the right-hand side), `sink` (where traced
//! signals go), `run` (the step loop).

mod equilibrium;
mod limiter;
mod model;
mod rhs;
mod run;
mod sink;
mod slots;

pub use limiter::{limiter, limiter_memory, Limit};
pub use model::Model;
pub(crate) use rhs::Aux;
pub(crate) use run::run;
pub(crate) use sink::{NoSink, Sink};
pub use slots::{NMAX, NP, NP_NO_PV};
