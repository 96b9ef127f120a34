//! [`GpuContext`]: device acquisition, pipelines, error scopes, bounded read-back.

use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use crate::error::{Error, Result};

use super::MAX_STORAGE_BUFFERS;

/// The compute pipelines of the five flow kernels (compiled once per context).
pub(crate) struct Pipelines {
    pub warp: wgpu::ComputePipeline,
    pub gradient: wgpu::ComputePipeline,
    pub horn_schunck: wgpu::ComputePipeline,
    pub downsample: wgpu::ComputePipeline,
    pub upsample: wgpu::ComputePipeline,
}

/// A wgpu device and queue on one adapter, with what the flow kernels need: cached pipelines, a record of
/// device loss and of errors raised outside error scopes, and a bound on how long a read-back may wait.
///
/// Create it once ([`GpuContext::new`], or [`GpuContext::with_device`] to inject a device) and reuse it for
/// every [`super::solve_flow_gpu`] call: the pipelines are compiled on first use.
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    /// [`Self::adapter_name`].
    name: String,
    /// Set by the device-lost callback: the reason and message.
    lost: Arc<Mutex<Option<String>>>,
    /// Set by the uncaptured-error handler (errors raised outside our error scopes).
    uncaptured: Arc<Mutex<Option<String>>>,
    pipelines: Mutex<Option<Arc<Pipelines>>>,
    poll_timeout: Duration,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.info.name)
            .field("backend", &self.info.backend)
            .field("device_type", &self.info.device_type)
            .field("poll_timeout", &self.poll_timeout)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Default bound on one wait for the GPU (native): 120 s.
pub const DEFAULT_POLL_TIMEOUT: Duration = Duration::from_secs(120);

impl GpuContext {
    /// Requests an adapter (any backend, high-performance preference; software adapters such as lavapipe or
    /// SwiftShader are accepted, and a fallback adapter is tried when no other exists) and a device with
    /// `Limits::downlevel_defaults()` raised only where the kernels need it: [`MAX_STORAGE_BUFFERS`] storage
    /// buffers per stage, and the adapter's own `max_storage_buffer_binding_size` / `max_buffer_size` (so that
    /// large cube maps fit where the adapter allows them).
    ///
    /// Natively the instance honours wgpu's environment variables (`WGPU_BACKEND=vulkan|gl|...`,
    /// `WGPU_ADAPTER_NAME`).
    ///
    /// # Errors
    /// [`Error::Gpu`] when there is no adapter, the adapter cannot run compute shaders or lacks a needed
    /// limit, or the device request fails.
    pub async fn new() -> Result<Self> {
        #[cfg(not(target_arch = "wasm32"))]
        let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        #[cfg(target_arch = "wasm32")]
        let desc = {
            // wgpu's WebGPU backend panics outside a window or dedicated worker: look first.
            if !browser_has_webgpu() {
                return Err(Error::Gpu("no WebGPU here (navigator.gpu is missing: browser without WebGPU, or not a window / dedicated worker)".into()));
            }
            wgpu::InstanceDescriptor::new_without_display_handle()
        };
        let instance = wgpu::Instance::new(desc);
        let mut options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        };
        let adapter = match instance.request_adapter(&options).await {
            Ok(a) => a,
            Err(first) => {
                options.force_fallback_adapter = true;
                instance
                    .request_adapter(&options)
                    .await
                    .map_err(|_| Error::Gpu(format!("no GPU adapter found ({first})")))?
            }
        };
        let info = adapter.get_info();
        let caps = adapter.get_downlevel_capabilities();
        if !caps.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
            return Err(Error::Gpu(format!("adapter '{}' ({:?}) cannot run compute shaders", info.name, info.backend)));
        }
        let available = adapter.limits();
        let mut required = wgpu::Limits::downlevel_defaults().using_alignment(available.clone());
        required.max_storage_buffers_per_shader_stage = required.max_storage_buffers_per_shader_stage.max(MAX_STORAGE_BUFFERS);
        required.max_storage_buffer_binding_size = required.max_storage_buffer_binding_size.max(available.max_storage_buffer_binding_size);
        required.max_buffer_size = required.max_buffer_size.max(available.max_buffer_size);
        let mut missing = Vec::new();
        required.check_limits_with_fail_fn(&available, false, |name, want, have| missing.push(format!("{name}: need {want}, adapter has {have}")));
        if !missing.is_empty() {
            return Err(Error::Gpu(format!("adapter '{}' ({:?}) lacks limits: {}", info.name, info.backend, missing.join("; "))));
        }
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("cubecorr optical flow"),
                required_features: wgpu::Features::empty(),
                required_limits: required,
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| Error::Gpu(format!("device request on adapter '{}' ({:?}) failed: {e}", info.name, info.backend)))?;
        Ok(Self::with_device(device, queue, info))
    }

    /// Blocking [`Self::new`] (native only; runs the future with `pollster`).
    ///
    /// # Errors
    /// As [`Self::new`].
    #[cfg(not(target_arch = "wasm32"))]
    pub fn new_blocking() -> Result<Self> {
        pollster::block_on(Self::new())
    }

    /// Wraps an existing device and queue (tests inject a device with chosen limits this way). Installs a
    /// device-lost callback and an uncaptured-error handler (replacing any set before) so that neither
    /// panics; both are reported as [`Error::Gpu`] by the next call. `adapter_info` is only reported
    /// ([`Self::adapter_name`], [`Self::is_cpu_adapter`]).
    ///
    /// The device must allow [`MAX_STORAGE_BUFFERS`] storage buffers per shader stage; otherwise the first
    /// solve fails with [`Error::Gpu`].
    pub fn with_device(device: wgpu::Device, queue: wgpu::Queue, adapter_info: wgpu::AdapterInfo) -> Self {
        let lost = Arc::new(Mutex::new(None));
        let uncaptured = Arc::new(Mutex::new(None));
        {
            let lost = Arc::clone(&lost);
            device.set_device_lost_callback(move |reason, message| {
                *lock(&lost) = Some(format!("{reason:?}: {message}"));
            });
        }
        {
            let uncaptured = Arc::clone(&uncaptured);
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                let mut slot = lock(&uncaptured);
                if slot.is_none() {
                    *slot = Some(e.to_string());
                }
            }));
        }
        let name = if adapter_info.name.trim().is_empty() {
            let kind = if adapter_info.device_type == wgpu::DeviceType::Cpu { " (software)" } else { "" };
            format!("unnamed {:?} adapter{kind}", adapter_info.backend)
        } else {
            adapter_info.name.clone()
        };
        Self { device, queue, info: adapter_info, name, lost, uncaptured, pipelines: Mutex::new(None), poll_timeout: DEFAULT_POLL_TIMEOUT }
    }

    /// Sets the bound on one wait for the GPU (native; default [`DEFAULT_POLL_TIMEOUT`]). A solve that takes
    /// longer fails with [`Error::Gpu`] instead of hanging. On wasm32 the browser drives the GPU and this
    /// has no effect.
    pub fn with_poll_timeout(mut self, timeout: Duration) -> Self {
        self.poll_timeout = timeout;
        self
    }

    /// The adapter's name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)" for lavapipe; where the adapter gives
    /// none (browsers may hide it: Chromium's SwiftShader reports an empty description) a description such
    /// as "unnamed BrowserWebGpu adapter (software)".
    pub fn adapter_name(&self) -> &str {
        &self.name
    }

    /// The adapter's description (name, backend, device type, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Whether the adapter is a software rasteriser on the CPU (lavapipe, SwiftShader, WARP): correct but
    /// usually slower than the plain CPU kernels, so callers choosing automatically may prefer the CPU.
    pub fn is_cpu_adapter(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// `Ok` unless the device was lost or an error escaped the error scopes.
    ///
    /// # Errors
    /// [`Error::Gpu`] naming the loss reason or the uncaptured error.
    pub fn check_alive(&self) -> Result<()> {
        // Natively, device-lost callbacks run during polls: flush them (non-blocking).
        #[cfg(not(target_arch = "wasm32"))]
        let _ = self.device.poll(wgpu::PollType::Poll);
        if let Some(reason) = lock(&self.lost).clone() {
            return Err(Error::Gpu(format!("device lost ({reason})")));
        }
        if let Some(e) = lock(&self.uncaptured).take() {
            return Err(Error::Gpu(format!("uncaptured GPU error: {e}")));
        }
        Ok(())
    }

    /// Fails unless a storage buffer of `bytes` bytes fits the device's limits
    /// (`max_storage_buffer_binding_size` and `max_buffer_size`).
    ///
    /// # Errors
    /// [`Error::Gpu`] naming `what`, the size and the limit.
    pub fn check_storage_size(&self, what: &str, bytes: u64) -> Result<()> {
        let limits = self.device.limits();
        let max = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        if bytes > max {
            return Err(Error::Gpu(format!(
                "{what} needs a {bytes}-byte storage buffer, more than the device allows ({max} bytes, \
                 max_storage_buffer_binding_size of adapter '{}'); use a smaller resolution or the CPU flow",
                self.info.name
            )));
        }
        Ok(())
    }

    /// Compiles `wgsl` and creates a compute pipeline (automatic layout) for `entry_point`, inside error
    /// scopes, so an invalid shader or pipeline becomes an error instead of a panic.
    ///
    /// # Errors
    /// [`Error::Gpu`] with the compiler's or validator's message.
    pub async fn create_compute_pipeline(&self, label: &str, wgsl: &str, entry_point: &str) -> Result<wgpu::ComputePipeline> {
        self.check_alive()?;
        let scope = ErrorScopes::push(&self.device);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(wgsl.into()),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: None,
            module: &module,
            entry_point: Some(entry_point),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            cache: None,
        });
        scope.pop(&format!("pipeline '{label}'")).await?;
        self.check_alive()?;
        Ok(pipeline)
    }

    /// The five flow pipelines, compiled on first use.
    pub(crate) async fn pipelines(&self) -> Result<Arc<Pipelines>> {
        if let Some(p) = lock(&self.pipelines).as_ref() {
            return Ok(Arc::clone(p));
        }
        let limits = self.device.limits();
        if limits.max_storage_buffers_per_shader_stage < MAX_STORAGE_BUFFERS {
            return Err(Error::Gpu(format!(
                "the device allows {} storage buffers per shader stage, the flow kernels need {MAX_STORAGE_BUFFERS}",
                limits.max_storage_buffers_per_shader_stage
            )));
        }
        let p = Arc::new(Pipelines {
            warp: self.create_compute_pipeline("warp_step", super::WARP_STEP_WGSL, "main").await?,
            gradient: self.create_compute_pipeline("gradient_step", super::GRADIENT_STEP_WGSL, "main").await?,
            horn_schunck: self.create_compute_pipeline("horn_schunck_step", super::HORN_SCHUNCK_STEP_WGSL, "main").await?,
            downsample: self.create_compute_pipeline("downsample_step", super::DOWNSAMPLE_STEP_WGSL, "main").await?,
            upsample: self.create_compute_pipeline("upsample_flow_step", super::UPSAMPLE_FLOW_STEP_WGSL, "main").await?,
        });
        *lock(&self.pipelines) = Some(Arc::clone(&p));
        Ok(p)
    }

    /// Maps the `MAP_READ` buffers `staging` after submission `submission` and returns their contents as
    /// `f32`s. Natively waits at most the poll timeout; on wasm32 awaits the browser.
    pub(crate) async fn read_back(&self, staging: &[&wgpu::Buffer], submission: wgpu::SubmissionIndex) -> Result<Vec<Vec<f32>>> {
        let mut receivers = Vec::with_capacity(staging.len());
        for buffer in staging {
            let (tx, rx) = oneshot::<std::result::Result<(), wgpu::BufferAsyncError>>();
            buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| tx.send(r));
            receivers.push(rx);
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            let _ = &submission;
            match self.device.poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: Some(self.poll_timeout) }) {
                Ok(_) => {}
                Err(wgpu::PollError::Timeout) => {
                    return Err(Error::Gpu(format!("the GPU did not finish within {:?} (adapter '{}')", self.poll_timeout, self.info.name)));
                }
                Err(e) => return Err(Error::Gpu(format!("waiting for the GPU failed: {e}"))),
            }
        }
        #[cfg(target_arch = "wasm32")]
        let _ = submission;
        let mut out = Vec::with_capacity(staging.len());
        for (buffer, rx) in staging.iter().zip(receivers) {
            #[cfg(not(target_arch = "wasm32"))]
            let mapped = match rx.try_take() {
                Some(r) => r,
                None => {
                    self.check_alive()?;
                    return Err(Error::Gpu("buffer mapping did not complete after the GPU finished".into()));
                }
            };
            #[cfg(target_arch = "wasm32")]
            let mapped = rx.await;
            mapped.map_err(|e| Error::Gpu(format!("reading results back failed: {e}")))?;
            let values: Vec<f32> = {
                let view = buffer.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("reading results back failed: {e}")))?;
                view.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
            };
            buffer.unmap();
            out.push(values);
        }
        self.check_alive()?;
        Ok(out)
    }
}

/// Whether this global scope has the `Window` or `WorkerGlobalScope` constructor (wgpu's own test before it
/// reads `navigator.gpu`) and a `navigator.gpu` object.
#[cfg(target_arch = "wasm32")]
fn browser_has_webgpu() -> bool {
    let global = js_sys::global();
    let defined = |name: &str| js_sys::Reflect::get(&global, &name.into()).is_ok_and(|v| !v.is_undefined() && !v.is_null());
    if !(defined("Window") || defined("WorkerGlobalScope")) {
        return false;
    }
    js_sys::Reflect::get(&global, &"navigator".into())
        .ok()
        .filter(|n| n.is_object())
        .and_then(|n| js_sys::Reflect::get(&n, &"gpu".into()).ok())
        .is_some_and(|g| g.is_object())
}

/// Out-of-memory, validation and internal error scopes pushed together and popped in reverse order.
pub(crate) struct ErrorScopes {
    oom: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
    internal: wgpu::ErrorScopeGuard,
}

impl ErrorScopes {
    pub(crate) fn push(device: &wgpu::Device) -> Self {
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = device.push_error_scope(wgpu::ErrorFilter::Internal);
        Self { oom, validation, internal }
    }

    /// Pops the scopes; the first error caught becomes [`Error::Gpu`] prefixed with `context`.
    pub(crate) async fn pop(self, context: &str) -> Result<()> {
        let internal = self.internal.pop();
        let validation = self.validation.pop();
        let oom = self.oom.pop();
        let errors = [validation.await, oom.await, internal.await];
        if let Some(e) = errors.into_iter().flatten().next() {
            let kind = match &e {
                wgpu::Error::OutOfMemory { .. } => "out of GPU memory",
                wgpu::Error::Validation { .. } => "validation error",
                wgpu::Error::Internal { .. } => "internal error",
            };
            // One line for the CLI and the browser: wgpu's descriptions span several lines.
            let text = e.to_string();
            let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty() && *l != "Validation Error" && *l != "Caused by:").collect();
            return Err(Error::Gpu(format!("{context}: {kind}: {}", lines.join(" | "))));
        }
        Ok(())
    }
}

/// A one-value channel whose receiver is a future (for `map_async` callbacks; works natively and on wasm32).
struct Slot<T> {
    value: Option<T>,
    waker: Option<Waker>,
}

struct Sender<T>(Arc<Mutex<Slot<T>>>);
struct Receiver<T>(Arc<Mutex<Slot<T>>>);

fn oneshot<T>() -> (Sender<T>, Receiver<T>) {
    let slot = Arc::new(Mutex::new(Slot { value: None, waker: None }));
    (Sender(Arc::clone(&slot)), Receiver(slot))
}

impl<T> Sender<T> {
    fn send(self, value: T) {
        let waker = {
            let mut s = lock(&self.0);
            s.value = Some(value);
            s.waker.take()
        };
        if let Some(w) = waker {
            w.wake();
        }
    }
}

impl<T> Receiver<T> {
    #[cfg(not(target_arch = "wasm32"))]
    fn try_take(&self) -> Option<T> {
        lock(&self.0).value.take()
    }
}

impl<T> Future for Receiver<T> {
    type Output = T;
    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<T> {
        let mut s = lock(&self.0);
        match s.value.take() {
            Some(v) => Poll::Ready(v),
            None => {
                s.waker = Some(cx.waker().clone());
                Poll::Pending
            }
        }
    }
}
