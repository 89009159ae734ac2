//! wgpu device acquisition: adapter choice, the adapter's own limits requested at device
//! creation, an error sink that turns wgpu validation errors into [`Error::Gpu`] values.

use crate::core::error::{Error, Result};
use serde::Serialize;
use std::cell::RefCell;
use std::sync::{Arc, Mutex, Weak};

/// A context's list of wgpu errors not yet reported.
type Sink = Arc<Mutex<Vec<String>>>;

thread_local! {
    /// The sink of the context this thread last worked through ([`GpuContext::activate`]). wgpu
    /// has one uncaptured-error handler per device and calls it on the thread whose call failed,
    /// so with several contexts on one device (two detectors on a caller's device) the handler
    /// routes each error to the context that was working on that thread.
    static ACTIVE_SINK: RefCell<Weak<Mutex<Vec<String>>>> = const { RefCell::new(Weak::new()) };
}

/// A wgpu device and queue with what ssgd needs to know about them.
pub struct GpuContext {
    /// The device all buffers and pipelines are created on.
    pub device: wgpu::Device,
    /// The queue that runs recorded work.
    pub queue: wgpu::Queue,
    /// The adapter's description (name, backend, type, driver).
    pub info: wgpu::AdapterInfo,
    /// The device's limits (the adapter's own, as requested at creation).
    pub limits: wgpu::Limits,
    /// Features enabled on the device.
    pub features: wgpu::Features,
    errors: Sink,
}

/// What [`adapters`] reports of one adapter.
#[derive(Clone, Debug, Serialize)]
pub struct AdapterSummary {
    /// Adapter name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// Graphics API (Vulkan, Metal, Dx12, Gl).
    pub backend: String,
    /// Discrete, integrated, virtual, CPU or other.
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
    /// Largest storage buffer binding, bytes.
    pub max_storage_buffer_binding_size: u64,
    /// Largest buffer, bytes.
    pub max_buffer_size: u64,
    /// Workgroup memory, bytes.
    pub max_compute_workgroup_storage_size: u32,
    /// Invocations per workgroup.
    pub max_compute_invocations_per_workgroup: u32,
    /// Workgroups per dispatch dimension.
    pub max_compute_workgroups_per_dimension: u32,
    /// Whether GPU timestamps can be queried.
    pub timestamp_query: bool,
    /// Whether shader f16 is available.
    pub shader_f16: bool,
}

impl AdapterSummary {
    fn of(adapter: &wgpu::Adapter) -> Self {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let features = adapter.features();
        AdapterSummary {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_buffer_size: limits.max_buffer_size,
            max_compute_workgroup_storage_size: limits.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            timestamp_query: features.contains(wgpu::Features::TIMESTAMP_QUERY),
            shader_f16: features.contains(wgpu::Features::SHADER_F16),
        }
    }
}

/// Switches off Mesa's Vulkan device-select layer where it cannot work. With `XDG_RUNTIME_DIR`
/// unset (a service, a container, a login without a session) the layer tries a Wayland
/// connection on every Vulkan instance and prints "error: XDG_RUNTIME_DIR is invalid or not set"
/// (twice per instance). ssgd orders the adapters itself, so the layer has nothing to add:
/// `NODEVICE_SELECT=1` is set unless the caller set it. It sets an environment variable, so call
/// it at the start of `main`, before any other thread runs.
pub fn quiet_mesa_without_session() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() && std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        desc.backends = wgpu::Backends::PRIMARY;
    }
    wgpu::Instance::new(desc)
}

fn preference(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// The adapters wgpu finds (Vulkan, Metal, DX12; `WGPU_BACKEND` overrides), best first.
pub fn adapters() -> Vec<AdapterSummary> {
    sorted_adapters(&instance()).iter().map(AdapterSummary::of).collect()
}

fn sorted_adapters(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    let mut list = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    list.sort_by_key(|a| preference(a.get_info().device_type));
    list
}

impl GpuContext {
    /// Opens the best adapter: a discrete GPU before an integrated one before a software one.
    /// `SSGD_ADAPTER=substring` picks the first adapter whose name contains it.
    pub fn new() -> Result<Self> {
        let instance = instance();
        let list = sorted_adapters(&instance);
        let wanted = std::env::var("SSGD_ADAPTER").ok();
        let adapter = match &wanted {
            Some(w) => list.into_iter().find(|a| a.get_info().name.to_lowercase().contains(&w.to_lowercase())),
            None => list.into_iter().next(),
        }
        .ok_or_else(|| match &wanted {
            Some(w) => Error::Gpu(format!("no GPU adapter matches SSGD_ADAPTER={w:?} (see `ssgd info`)")),
            None => Error::Gpu(
                "no GPU adapter found (install a Vulkan driver, e.g. mesa-vulkan-drivers for lavapipe)".into(),
            ),
        })?;
        let limits = adapter.limits();
        let features = adapter.features() & (wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SHADER_F16);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ssgd"),
            required_features: features,
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::gpu("device creation failed", e))?;
        Ok(Self::assemble(device, queue, adapter.get_info()))
    }

    /// Wraps a device and queue that the caller created (e.g. an application's renderer), so
    /// that ssgd runs on the same device. `info` describes the adapter, for reports.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Self {
        Self::assemble(device, queue, info)
    }

    fn assemble(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Self {
        let errors: Sink = Arc::new(Mutex::new(Vec::new()));
        let own = Arc::downgrade(&errors);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Some(sink) = ACTIVE_SINK.with(|a| a.borrow().upgrade()).or_else(|| own.upgrade()) {
                if let Ok(mut v) = sink.lock() {
                    v.push(crate::core::error::one_line(&e.to_string()));
                }
            }
        }));
        let limits = device.limits();
        let features = device.features();
        GpuContext { device, queue, info, limits, features, errors }
    }

    /// Routes the wgpu errors raised on this thread from now on to this context (ssgd's GPU
    /// backend calls it whenever it records or allocates; a caller sharing the device may call it
    /// before its own wgpu calls to have their errors reported here).
    pub fn activate(&self) {
        ACTIVE_SINK.with(|a| {
            let mut a = a.borrow_mut();
            if !std::ptr::eq(a.as_ptr(), Arc::as_ptr(&self.errors)) {
                *a = Arc::downgrade(&self.errors);
            }
        });
    }

    /// Fails with the first wgpu error raised since the last call, if any.
    pub fn take_error(&self) -> Result<()> {
        let mut v = self.errors.lock().map_err(|_| Error::Gpu("error sink poisoned".into()))?;
        let first = v.drain(..).next();
        match first {
            Some(e) => Err(Error::Gpu(e)),
            None => Ok(()),
        }
    }

    /// The largest tensor, in bytes, that one kernel can bind.
    pub fn max_binding_bytes(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size)
    }
}
