//! The `krigopt` binary: parses the command line, builds the library's settings from it, calls
//! the library and prints (docs/cli.md).

mod commands;
mod progress;

use clap::Parser;
use commands::{dispatch, Cli};

fn main() {
    let cli = Cli::parse();
    if let Err(failure) = dispatch(cli) {
        eprintln!("krigopt: error: {}", failure.message());
        std::process::exit(failure.exit_code());
    }
}
