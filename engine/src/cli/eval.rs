//! `krigopt eval`: evaluate one point. (Being written.)

use super::Failure;
use clap::Args;

#[derive(Args, Debug)]
pub struct EvalArgs {}

pub fn run(_args: &EvalArgs) -> Result<(), Failure> {
    Err(Failure::Usage("krigopt eval is not implemented yet".into()))
}
