//! Finding an adapter, opening a device, and turning wgpu's error reporting into [`GpuError`]s.

use std::fmt;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::error::GpuError;

/// Storage buffers the caster binds in one stage.
const STORAGE_BUFFERS_NEEDED: u32 = 6;

/// Bytes of workgroup memory the caster uses (its per-column slice table).
const WORKGROUP_BYTES_NEEDED: u32 = 4096;

/// How to pick the adapter.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuOptions {
    /// Backends to search; `None` reads `WGPU_BACKEND` (e.g. `vulkan`, `gl`) and otherwise
    /// searches Vulkan and GL (the backends this crate is built with).
    pub backends: Option<wgpu::Backends>,
    /// Prefer a discrete GPU (`HighPerformance`) or an integrated one.
    pub power_preference: wgpu::PowerPreference,
    /// Accept only a software adapter (llvmpipe / lavapipe): what the parity tests run on.
    pub force_fallback_adapter: bool,
    /// How long to wait for one batch before reporting [`GpuError::Timeout`].
    pub timeout: Duration,
    /// Most agents in one dispatch (`None`: as many as the device's buffer limits allow). A
    /// batch with more agents takes several dispatches.
    pub max_agents_per_pass: Option<u32>,
    /// Most bytes in any one buffer the caster allocates (`None`: the device's own limits,
    /// `max_buffer_size` and `max_storage_buffer_binding_size`). A cap below one agent's image
    /// (12 KiB for the paper camera) makes every cast fail with [`GpuError::TooLarge`]: for
    /// testing the fallback on a small adapter, or to leave memory to other work.
    pub max_buffer_bytes: Option<u64>,
    /// Time each dispatch on the GPU's clock ([`crate::CastTimings::dispatch`]), where the
    /// adapter has timestamp queries. Costs one more wait per batch: for benchmarks.
    pub profile: bool,
}

impl Default for GpuOptions {
    fn default() -> Self {
        Self {
            backends: None,
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            timeout: Duration::from_secs(120),
            max_agents_per_pass: None,
            max_buffer_bytes: None,
            profile: false,
        }
    }
}

impl GpuOptions {
    /// The backends these options search, in order: the ones named (in `backends` or
    /// `WGPU_BACKEND`) together, else Vulkan and then GL (probing GL only when Vulkan has no
    /// adapter keeps EGL's warnings out of the log).
    pub fn search_order(&self) -> Vec<wgpu::Backends> {
        match self.backends.or_else(wgpu::Backends::from_env) {
            Some(named) => vec![named],
            None => vec![wgpu::Backends::VULKAN, wgpu::Backends::GL],
        }
    }
}

/// Which adapter runs the sensors, for logs and reports.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterSummary {
    /// The adapter's name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// `Vulkan`, `Gl`, ...
    pub backend: String,
    /// `DiscreteGpu`, `Cpu` (a software rasteriser), ...
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
}

impl AdapterSummary {
    fn of(info: &wgpu::AdapterInfo) -> Self {
        let driver = match (info.driver.is_empty(), info.driver_info.is_empty()) {
            (false, false) => format!("{} {}", info.driver, info.driver_info),
            (false, true) => info.driver.clone(),
            (true, _) => info.driver_info.clone(),
        };
        Self {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver,
        }
    }

    /// True for a software adapter (llvmpipe, lavapipe, WARP, SwiftShader).
    pub fn is_software(&self) -> bool {
        self.device_type == format!("{:?}", wgpu::DeviceType::Cpu)
    }
}

impl fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}, {}", self.name, self.backend, self.device_type)?;
        if !self.driver.is_empty() {
            write!(f, ", {}", self.driver)?;
        }
        f.write_str(")")
    }
}

/// The first error wgpu reported outside an error scope, or the loss of the device: once set,
/// every later call reports it.
#[derive(Clone, Debug, Default)]
pub(crate) struct Fault(Arc<Mutex<Option<GpuError>>>);

impl Fault {
    fn set(&self, error: GpuError) {
        if let Ok(mut slot) = self.0.lock() {
            slot.get_or_insert(error);
        }
    }

    /// The recorded fault, if any.
    pub(crate) fn get(&self) -> Option<GpuError> {
        self.0.lock().ok().and_then(|slot| slot.clone())
    }
}

/// An open device and what the caster needs to know about it.
#[derive(Debug)]
pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub summary: AdapterSummary,
    pub limits: wgpu::Limits,
    pub timestamps: bool,
    pub timestamp_period_ns: f32,
    pub fault: Fault,
    pub timeout: Duration,
    pub max_agents_per_pass: Option<u32>,
}

/// Blocks on a wgpu future (adapter and device requests, error scopes). wgpu-core resolves
/// these without a runtime, so a simple block-on is enough.
pub(crate) fn block_on<F: Future>(future: F) -> F::Output {
    pollster::block_on(future)
}

/// Opens the adapter `options` pick and a device with its full limits.
pub(crate) fn open(options: &GpuOptions) -> Result<Gpu, GpuError> {
    let mut failures = Vec::new();
    let mut found = None;
    for backends in options.search_order() {
        match request_adapter(options, backends) {
            Ok(adapter) => {
                found = Some(adapter);
                break;
            }
            Err(reason) => failures.push((backends, reason)),
        }
    }
    let Some(adapter) = found else {
        let names: Vec<String> = failures.iter().map(|(b, _)| backend_names(*b)).collect();
        let reason = match failures.as_slice() {
            [(_, only)] => only.clone(),
            all => all.iter().map(|(b, r)| format!("{}: {r}", backend_names(*b))).collect::<Vec<_>>().join("; "),
        };
        return Err(GpuError::NoAdapter { backends: names.join(", then "), reason });
    };
    let summary = AdapterSummary::of(&adapter.get_info());
    check_suitable(&adapter, &summary)?;
    let mut limits = adapter.limits();
    let timestamps = options.profile && adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
    let required_features = if timestamps { wgpu::Features::TIMESTAMP_QUERY } else { wgpu::Features::empty() };
    let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("cavenav_gpu"),
        required_features,
        required_limits: limits.clone(),
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    }))
    .map_err(|e| GpuError::RequestDevice { adapter: summary.to_string(), reason: e.to_string() })?;
    let fault = Fault::default();
    let lost = fault.clone();
    device.set_device_lost_callback(move |reason, message| {
        lost.set(GpuError::DeviceLost(format!("{reason:?}: {message}")))
    });
    // wgpu's default handler panics on an error outside a scope: record it instead, and let the
    // next call report it.
    let uncaptured = fault.clone();
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
        uncaptured.set(match e {
            wgpu::Error::OutOfMemory { .. } => GpuError::OutOfMemory { what: "a queued GPU operation", bytes: 0 },
            other => GpuError::Validation { during: "a queued GPU operation", message: other.to_string() },
        })
    }));
    let timestamp_period_ns = queue.get_timestamp_period();
    // The caster's own view of the limits (the device keeps the adapter's).
    if let Some(cap) = options.max_buffer_bytes {
        limits.max_buffer_size = limits.max_buffer_size.min(cap);
        limits.max_storage_buffer_binding_size = limits.max_storage_buffer_binding_size.min(cap);
    }
    Ok(Gpu {
        device,
        queue,
        summary,
        limits,
        timestamps,
        timestamp_period_ns,
        fault,
        timeout: options.timeout,
        max_agents_per_pass: options.max_agents_per_pass,
    })
}

/// `VULKAN | GL`, for messages.
fn backend_names(backends: wgpu::Backends) -> String {
    let names: Vec<&str> = backends.iter_names().map(|(name, _)| name).collect();
    if names.is_empty() {
        "no backend".into()
    } else {
        names.join(" | ")
    }
}

fn request_adapter(options: &GpuOptions, backends: wgpu::Backends) -> Result<wgpu::Adapter, String> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    desc.flags = wgpu::InstanceFlags::from_build_config().with_env();
    let instance = wgpu::Instance::new(desc);
    block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: options.power_preference,
        force_fallback_adapter: options.force_fallback_adapter,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .map_err(|e| e.to_string())
}

fn check_suitable(adapter: &wgpu::Adapter, summary: &AdapterSummary) -> Result<(), GpuError> {
    let unsuitable = |why: String| Err(GpuError::Unsuitable { adapter: summary.to_string(), why });
    let caps = adapter.get_downlevel_capabilities();
    if !caps.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
        return unsuitable("no compute shaders (GL needs 4.3 or GLES 3.1)".into());
    }
    let l = adapter.limits();
    if l.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS_NEEDED {
        return unsuitable(format!(
            "{} storage buffers per stage, {STORAGE_BUFFERS_NEEDED} needed",
            l.max_storage_buffers_per_shader_stage
        ));
    }
    if l.max_compute_workgroup_storage_size < WORKGROUP_BYTES_NEEDED {
        return unsuitable(format!(
            "{} bytes of workgroup memory, {WORKGROUP_BYTES_NEEDED} needed",
            l.max_compute_workgroup_storage_size
        ));
    }
    if l.max_compute_invocations_per_workgroup < 64 || l.max_compute_workgroup_size_x < 64 {
        return unsuitable("workgroups of 64 invocations are not supported".into());
    }
    Ok(())
}

impl Gpu {
    /// Fails if the device was lost or an error escaped a scope since the last call.
    pub(crate) fn check_alive(&self) -> Result<(), GpuError> {
        match self.fault.get() {
            Some(error) => Err(error),
            None => Ok(()),
        }
    }

    /// Runs `make` inside out-of-memory and validation error scopes.
    pub(crate) fn scoped<T>(
        &self,
        during: &'static str,
        bytes: u64,
        make: impl FnOnce(&wgpu::Device) -> T,
    ) -> Result<T, GpuError> {
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let memory = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let made = make(&self.device);
        let oom = block_on(memory.pop());
        let invalid = block_on(validation.pop());
        if oom.is_some() {
            return Err(GpuError::OutOfMemory { what: during, bytes });
        }
        if let Some(e) = invalid {
            return Err(GpuError::Validation { during, message: e.to_string() });
        }
        Ok(made)
    }

    /// The largest buffer of `usage` the device allows (storage buffers are bound whole, so
    /// the binding limit applies to them).
    pub(crate) fn buffer_limit(&self, usage: wgpu::BufferUsages) -> u64 {
        if usage.contains(wgpu::BufferUsages::STORAGE) {
            self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size)
        } else {
            self.limits.max_buffer_size
        }
    }

    /// A buffer of `size` bytes (at least 4), after checking the device's limits.
    pub(crate) fn buffer(
        &self,
        what: &'static str,
        size: u64,
        usage: wgpu::BufferUsages,
    ) -> Result<wgpu::Buffer, GpuError> {
        let size = size.max(4).next_multiple_of(4);
        let limit = self.buffer_limit(usage);
        if size > limit {
            return Err(GpuError::TooLarge { what, needed: size, limit });
        }
        self.scoped(what, size, |device| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(what), size, usage, mapped_at_creation: false })
        })
    }

    /// Waits for all submitted work, within the timeout.
    pub(crate) fn wait(&self, during: &'static str) -> Result<(), GpuError> {
        let poll = self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(self.timeout) });
        match poll {
            Ok(_) => self.check_alive(),
            Err(wgpu::PollError::Timeout) => Err(GpuError::Timeout { during, seconds: self.timeout.as_secs() }),
            Err(e) => Err(GpuError::DeviceLost(e.to_string())),
        }
    }

    /// Maps `slices` for reading and waits for them (one wait for all).
    pub(crate) fn map_read(&self, slices: &[wgpu::BufferSlice<'_>], during: &'static str) -> Result<(), GpuError> {
        let done = Arc::new(Mutex::new(Vec::with_capacity(slices.len())));
        for slice in slices {
            let sink = done.clone();
            slice.map_async(wgpu::MapMode::Read, move |result| {
                if let Ok(mut results) = sink.lock() {
                    results.push(result);
                }
            });
        }
        self.wait(during)?;
        let results = done.lock().map(|r| r.clone()).unwrap_or_default();
        if results.len() != slices.len() {
            return Err(GpuError::DeviceLost(format!("mapping {during} never completed")));
        }
        match results.into_iter().find_map(Result::err) {
            Some(e) => Err(GpuError::DeviceLost(format!("mapping {during}: {e}"))),
            None => Ok(()),
        }
    }
}
