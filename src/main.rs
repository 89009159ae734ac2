//! The `ssgd` command line.

use clap::{Parser, Subcommand};
use ssgd::backend::gpu;
use std::process::ExitCode;

/// SS-GD grasp detection on the GPU (wgpu) or CPU.
#[derive(Parser)]
#[command(name = "ssgd", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List GPU adapters, the one ssgd would choose, and its key limits and features.
    Info {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn info(json: bool) -> ssgd::Result<()> {
    let list = gpu::adapters();
    let chosen = gpu::GpuContext::new().ok().map(|c| c.info.name.clone());
    let backend = if chosen.is_some() { "gpu" } else { "cpu" };
    if json {
        let v = serde_json::json!({ "adapters": list, "chosen": chosen, "backend": backend });
        println!("{}", serde_json::to_string_pretty(&v).map_err(|e| ssgd::Error::Input(e.to_string()))?);
        return Ok(());
    }
    if list.is_empty() {
        println!("no GPU adapter found: ssgd will run on the CPU backend");
    }
    for a in &list {
        let mark = if Some(&a.name) == chosen.as_ref() { "*" } else { " " };
        println!("{mark} {} ({}, {}, driver {})", a.name, a.backend, a.device_type, a.driver);
        println!("    max storage binding {} MiB, max buffer {} MiB, workgroup storage {} KiB, {} invocations/workgroup, {} workgroups/dim",
            a.max_storage_buffer_binding_size >> 20, a.max_buffer_size >> 20, a.max_compute_workgroup_storage_size >> 10,
            a.max_compute_invocations_per_workgroup, a.max_compute_workgroups_per_dimension);
        println!("    timestamp queries: {}, shader f16: {}", a.timestamp_query, a.shader_f16);
    }
    println!("backend: {backend}{}", chosen.map(|c| format!(" on {c}")).unwrap_or_default());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info { json } => info(json),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
