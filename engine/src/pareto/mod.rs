//! Several objectives (issue 15): the Pareto archive, the exact hypervolume and the ParEGO
//! scalarisation that lets the single-objective strategies search a front.
//!
//! Every value here is in the engine's *minimised* sense: a caller applies each objective's sign
//! (its direction) before handing values in. Nothing here does I/O.

pub mod archive;
pub mod hypervolume;
pub mod objectives;
pub mod parego;

pub use archive::{dominates, Member, ParetoArchive};
pub use hypervolume::{derived_reference, hypervolume, HypervolumeError};
pub use objectives::{MultiObjective, MAX_OBJECTIVES};
pub use parego::{augmented_chebyshev, lattice_weights, normalise, scalarise, RHO};
