//! Where the signals of a traced run go: [`Sink`] is called at every accepted point; the fast
//! path uses [`NoSink`], which compiles to nothing.

use super::rhs::Aux;

/// Receives the lane-0 signals at every accepted point (the traced run); the fast path uses
/// [`NoSink`], which compiles to nothing.
pub(crate) trait Sink {
    const ACTIVE: bool;
    fn record(&mut self, step: usize, t: f64, df: f64, aux: &Aux<1>, on: bool);
}

pub(crate) struct NoSink;

impl Sink for NoSink {
    const ACTIVE: bool = false;
    fn record(&mut self, _: usize, _: f64, _: f64, _: &Aux<1>, _: bool) {}
}
