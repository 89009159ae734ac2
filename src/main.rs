//! The `ssgd` command line (see `ssgd --help`).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    ssgd::host_memory::keep_freed_memory();
    let cli = ssgd::cli::Cli::parse();
    match ssgd::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
