//! `krigopt plugin list|info`. (Being written.)

use super::Failure;
use clap::Subcommand;

#[derive(Subcommand, Debug)]
pub enum PluginCommand {
    /// Plugins found in the discovery directories.
    List,
}

pub fn run(_cmd: &PluginCommand) -> Result<(), Failure> {
    Err(Failure::Usage("krigopt plugin is not implemented yet".into()))
}
