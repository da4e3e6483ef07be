//! krigopt: an ask/tell surrogate optimization engine with DACE-style kriging.
//!
//! The core (space, design, kriging, strategy, optimizer) does no I/O; only `run`, `serve` and
//! `cli` touch the outside world.

pub mod checkpoint;
pub mod cli;
pub mod design;
pub mod interrupt;
pub mod journal;
pub mod kriging;
pub mod optimizer;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod sampling;
pub mod serve;
pub mod space;
pub mod strategy;
pub mod surrogate_panel;
pub mod table;
pub mod testdata;
pub mod worker;
