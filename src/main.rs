//! The `ssgd` command line (see `ssgd --help`).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    ssgd::core::host_memory::keep_freed_memory();
    ssgd::backend::gpu::quiet_mesa_without_session();
    let cli = ssgd::cli::Cli::parse();
    match ssgd::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
