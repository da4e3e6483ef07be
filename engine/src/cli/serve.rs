//! `krigopt serve`: the ask/tell server (PROTOCOL.md). (Being written.)

use super::Failure;
use clap::Args;

#[derive(Args, Debug)]
pub struct ServeArgs {}

pub fn run(_args: &ServeArgs) -> Result<(), Failure> {
    Err(Failure::Usage(
        "krigopt serve is not implemented yet".into(),
    ))
}
