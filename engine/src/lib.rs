//! krigopt: an ask/tell surrogate optimization engine with DACE-style kriging.
//!
//! The core (space, design, kriging, strategy, optimizer) does no I/O; only `run`, `serve` and
//! `cli` touch the outside world.

pub mod checkpoint;
pub mod decimal;
pub mod design;
pub mod evaluate;
pub mod init;
pub mod interrupt;
pub mod journal;
pub mod kriging;
pub mod optimizer;
pub mod params;
pub mod pareto;
pub mod progress;
pub mod run;
pub mod sampling;
pub mod seeds;
pub mod serve;
pub mod settings;
pub mod space;
pub mod strategy;
pub mod surrogate_panel;
pub mod table;
pub mod testdata;
pub mod trace;
pub mod worker;
