//! `krigopt init DIR`: a worker skeleton and a problem file to start from (docs/cli.md).

use super::Failure;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct InitArgs {
    /// The folder to write worker.py and problem.toml into (created if missing; existing files
    /// are never overwritten).
    #[arg(default_value = ".")]
    pub dir: PathBuf,
}

pub fn run(args: &InitArgs) -> Result<(), Failure> {
    let written = krigopt::init::write_skeleton(&args.dir).map_err(|e| match e {
        krigopt::init::InitError::Exists(_) => Failure::Usage(e.to_string()),
        krigopt::init::InitError::Io { .. } => Failure::Run(e.to_string()),
    })?;
    for p in &written {
        eprintln!("wrote {}", p.display());
    }
    eprintln!(
        "next: cd {} && krigopt run --config problem.toml   (then open the run folder's \
         report.html, or read its trials.csv)",
        args.dir.display()
    );
    Ok(())
}
