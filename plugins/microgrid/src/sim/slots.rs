//! The layout of the state vector: plant slots, then the controller's sections; and the four
//! limiter slots.

use crate::controller::MAX_BRANCH;

// Plant state slots.
pub(crate) const GW: usize = 0; // wind noise filter G_w φ_w
pub(crate) const GS: usize = 1; // solar noise filter
pub(crate) const GL1: usize = 2; // load filter, first term
pub(crate) const GL2: usize = 3; // load filter, second term
pub(crate) const WTG: usize = 4;
pub(crate) const FC1: usize = 5;
pub(crate) const FC2: usize = 6;
pub(crate) const FC3: usize = 7;
pub(crate) const GOV: usize = 8;
pub(crate) const TUR: usize = 9;
pub(crate) const FE: usize = 10;
pub(crate) const BE: usize = 11;
pub(crate) const DF: usize = 12;
pub(crate) const PV1: usize = 13;
pub(crate) const PV2: usize = 14;
/// Number of plant slots (the controller's follow). The last two (PV1, PV2) exist only with
/// `pv_lags = true`; otherwise the controller starts at slot [`NP_NO_PV`].
pub const NP: usize = 15;
/// Plant states without the PV lags.
pub const NP_NO_PV: usize = 13;
/// State slots: plant plus the largest controller.
pub const NMAX: usize = NP + 2 * MAX_BRANCH;

/// Limiter slots.
pub(crate) const L_FC: usize = 0;
pub(crate) const L_DEG: usize = 1;
pub(crate) const L_FESS: usize = 2;
pub(crate) const L_BESS: usize = 3;
