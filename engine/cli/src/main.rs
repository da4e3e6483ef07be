use clap::Parser;
use krigopt::cli::{dispatch, Cli};

fn main() {
    let cli = Cli::parse();
    if let Err(failure) = dispatch(cli) {
        eprintln!("krigopt: error: {}", failure.message());
        std::process::exit(failure.exit_code());
    }
}
