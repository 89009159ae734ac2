//! `ssgd info`: adapters, the chosen backend, limits and features, and where the default weights
//! come from.

use crate::backend::gpu;
use crate::core::error::Result;
use crate::weights::Shipped;

/// Arguments of `ssgd info`.
#[derive(clap::Args)]
pub struct InfoArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Prints what wgpu finds.
pub fn run(args: &InfoArgs) -> Result<()> {
    let list = gpu::adapters();
    let chosen = gpu::GpuContext::new().ok().map(|c| c.info.name.clone());
    let backend = if chosen.is_some() { "gpu" } else { "cpu" };
    let weights = serde_json::json!({
        "segmentation": Shipped::Segmentation.origin(),
        "grasp": Shipped::Grasp.origin(),
    });
    if args.json {
        let v =
            serde_json::json!({ "adapters": list, "chosen": chosen, "backend": backend, "default_weights": weights });
        return super::emit_json(&v, None);
    }
    if list.is_empty() {
        println!("no GPU adapter found: ssgd will run on the CPU backend");
    }
    for a in &list {
        let mark = if Some(&a.name) == chosen.as_ref() { "*" } else { " " };
        println!("{mark} {} ({}, {}, driver {})", a.name, a.backend, a.device_type, a.driver);
        println!(
            "    max storage binding {} MiB, max buffer {} MiB, workgroup storage {} KiB, {} invocations/workgroup, {} workgroups/dim",
            a.max_storage_buffer_binding_size >> 20,
            a.max_buffer_size >> 20,
            a.max_compute_workgroup_storage_size >> 10,
            a.max_compute_invocations_per_workgroup,
            a.max_compute_workgroups_per_dimension
        );
        println!("    timestamp queries: {}, shader f16: {}", a.timestamp_query, a.shader_f16);
    }
    println!("backend: {backend}{}", chosen.map(|c| format!(" on {c}")).unwrap_or_default());
    for s in [Shipped::Segmentation, Shipped::Grasp] {
        println!("default {}: {}", s.file_name(), s.origin());
    }
    Ok(())
}
