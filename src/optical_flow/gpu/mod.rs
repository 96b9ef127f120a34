//! WGSL compute twins of the CPU reference kernels in [`super::cpu`], run through wgpu (feature `gpu`).
//!
//! - [`GpuContext`]: an adapter's device and queue (any backend: Vulkan, Metal, DX12, GL natively — Mesa
//!   lavapipe works without a GPU — and the browser's WebGPU on wasm32), the cached compute pipelines, error
//!   handling (error scopes, device loss, bounded polling);
//! - [`solve_flow_gpu`]: the whole coarse-to-fine Horn-Schunck solve of [`super::solve_flow`] on the GPU,
//!   one command buffer per call: images uploaded once, the pyramid built on the GPU, all faces and channels in
//!   one dispatch per kernel, flow ping-ponged between two GPU buffers, only the final flow read back;
//! - one-dispatch runs of each kernel ([`warp_step`], [`gradient_step`], [`horn_schunck_step`],
//!   [`downsample_step`], [`upsample_flow_step`]) for parity tests against their CPU twins.
//!
//! Each kernel is one `.wgsl` file named after its CPU twin (`gpu/horn_schunck_step.wgsl` and
//! [`super::cpu::horn_schunck_step`]), with bindings in the order "uniform parameters, read-only inputs,
//! outputs", entry point `main` and workgroup size [`super::cpu::WORKGROUP_SIZE`]² (2-D kernels) over
//! `(x, y, face)` or `(x, y, plane)`. The parameter blocks are the `#[repr(C)]` structs of [`super::params`],
//! uploaded unchanged as uniforms (their WGSL mirrors are in each shader).
//!
//! All arithmetic is `f32` on both sides and every kernel evaluates the same expressions in the same order;
//! differences come only from fused multiply-adds and the GPU's division (2.5 ulp in WGSL). Measured bounds are
//! in `tests/gpu.rs`.
//!
//! Entry points are `async`: natively block with `solve_flow_gpu_blocking` (pollster), on wasm32 await
//! them (`wasm_bindgen_futures`).

mod context;
mod solve;

pub use context::{GpuContext, DEFAULT_POLL_TIMEOUT};
pub use solve::{
    downsample_step, gradient_step, horn_schunck_step, solve_flow_gpu, solve_flow_gpu_with_stats, upsample_flow_step, warp_step,
    GpuLevelStats, GpuSolveStats,
};

#[cfg(not(target_arch = "wasm32"))]
pub use solve::solve_flow_gpu_blocking;

use super::params::{KernelParams, ResampleParams};

/// WGSL source of the warp kernel (twin of [`super::cpu::warp_step`], both images in one dispatch).
pub const WARP_STEP_WGSL: &str = include_str!("warp_step.wgsl");
/// WGSL source of the motion-tensor kernel (twin of [`super::cpu::gradient_step`]).
pub const GRADIENT_STEP_WGSL: &str = include_str!("gradient_step.wgsl");
/// WGSL source of the Jacobi kernel (twin of [`super::cpu::horn_schunck_step`]).
pub const HORN_SCHUNCK_STEP_WGSL: &str = include_str!("horn_schunck_step.wgsl");
/// WGSL source of the 2 x 2 box downsampling kernel (twin of [`super::cpu::downsample_step`]).
pub const DOWNSAMPLE_STEP_WGSL: &str = include_str!("downsample_step.wgsl");
/// WGSL source of the flow upsampling kernel (twin of [`super::cpu::upsample_flow_step`]).
pub const UPSAMPLE_FLOW_STEP_WGSL: &str = include_str!("upsample_flow_step.wgsl");

/// Number of storage buffers the widest kernel binds in one shader stage (warp: 2 images, flow, 2 outputs;
/// gradient: 2 images, weights, flow, motion). `Limits::downlevel_defaults()` allows 4, so the device request
/// raises it to this (every WebGPU adapter allows 8).
pub const MAX_STORAGE_BUFFERS: u32 = 5;

// SAFETY: both structs are `#[repr(C)]`, made only of 4-byte `u32`/`f32` fields (every bit pattern is valid),
// and have no padding: their size equals the sum of their fields' sizes (checked below), so they are `Pod`.
// Implemented here (not derived in `params.rs`) so that the CPU code does not depend on bytemuck.
unsafe impl bytemuck::Zeroable for KernelParams {}
unsafe impl bytemuck::Pod for KernelParams {}
unsafe impl bytemuck::Zeroable for ResampleParams {}
unsafe impl bytemuck::Pod for ResampleParams {}

const _: () = assert!(std::mem::size_of::<KernelParams>() == 8 * 4);
const _: () = assert!(std::mem::align_of::<KernelParams>() == 4);
const _: () = assert!(std::mem::size_of::<ResampleParams>() == 8 * 4);
const _: () = assert!(std::mem::align_of::<ResampleParams>() == 4);
