//! GPU kernels (`optical_flow::gpu`) against their CPU twins (`optical_flow::cpu`), and the GPU error paths.
//!
//! Runs on whatever adapter wgpu finds (Mesa lavapipe where there is no GPU; `WGPU_BACKEND=gl` picks the GL
//! backend) and skips with a printed message when there is none. Sizes are small: lavapipe is 15-25x slower
//! than the CPU kernels.
//!
//! Tolerances. Measured on lavapipe (llvmpipe, LLVM 15.0.6) through both the Vulkan and the GL backend
//! (`WGPU_BACKEND=gl`): every kernel and every whole solve here is bit-identical to the CPU (max |gpu - cpu|
//! = 0; the figures are printed by each test). The asserted bounds leave room for hardware GPUs, which may fuse
//! multiply-adds and divide with 2.5 ulp (WGSL):
//! - single kernels: max |gpu - cpu| <= 1e-5 x (max |cpu| + 1);
//! - whole solves (1-3 levels, 50 Jacobi iterations, 1-2 warps): max |gpu - cpu| <= 1e-4 x (max |flow| + 1)
//!   (Jacobi with omega <= 1 is contractive, so rounding differences do not grow with the iterations).
#![cfg(all(feature = "gpu", not(target_arch = "wasm32")))]

use cubecorr::optical_flow::cpu;
use cubecorr::optical_flow::gpu::{self, GpuContext};
use cubecorr::optical_flow::{solve_flow, ImageStack, KernelParams, ResampleParams, SolveSettings};
use cubecorr::Error;

const KERNEL_TOL: f32 = 1e-5;
const SOLVE_TOL: f32 = 1e-4;

fn init_env() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            let dir = std::env::temp_dir().join("cubecorr-xdg-runtime");
            if std::fs::create_dir_all(&dir).is_ok() {
                #[cfg(unix)]
                {
                    use std::os::unix::fs::PermissionsExt;
                    let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
                }
                std::env::set_var("XDG_RUNTIME_DIR", &dir);
            }
        }
    });
}

/// The context, or `None` (with a message) where there is no usable adapter.
fn context(test: &str) -> Option<GpuContext> {
    init_env();
    match GpuContext::new_blocking() {
        Ok(ctx) => {
            println!("{test}: adapter {} ({:?}, {:?})", ctx.adapter_name(), ctx.adapter_info().backend, ctx.adapter_info().device_type);
            Some(ctx)
        }
        Err(e) => {
            println!("{test}: skipped, no usable GPU adapter: {e}");
            None
        }
    }
}

struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }
    fn vec(&mut self, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| self.uniform(lo, hi)).collect()
    }
}

/// `max |a - b|` and `max |b|`.
fn compare(a: &[f32], b: &[f32]) -> (f32, f32) {
    assert_eq!(a.len(), b.len());
    let mut diff = 0.0f32;
    let mut scale = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        assert!(y.is_finite(), "non-finite CPU value");
        assert!(x.is_finite(), "non-finite GPU value");
        diff = diff.max((x - y).abs());
        scale = scale.max(y.abs());
    }
    (diff, scale)
}

fn assert_close(what: &str, gpu: &[f32], cpu: &[f32], tol: f32) {
    let (diff, scale) = compare(gpu, cpu);
    println!("{what}: max |gpu - cpu| = {diff:.3e}, max |cpu| = {scale:.3e}, relative {:.3e}", diff / (scale + 1.0));
    assert!(diff <= tol * (scale + 1.0), "{what}: max |gpu - cpu| = {diff:e} > {tol:e} x ({scale:e} + 1)");
}

fn params(width: u32, height: u32, faces: u32, channels: u32, warp_split: f32) -> KernelParams {
    KernelParams { width, height, faces, channels, alpha2: 0.25, omega: 1.0, warp_split, _pad: 0 }
}

/// For each face of `p`, calls `f(x, y, face)` on every pixel (the CPU dispatch).
fn for_pixels(p: &KernelParams, mut f: impl FnMut(u32, u32, u32)) {
    for face in 0..p.faces {
        for y in 0..p.height {
            for x in 0..p.width {
                f(x, y, face);
            }
        }
    }
}

#[test]
fn wgsl_sources_use_the_cpu_workgroup_size_and_bindings() {
    let wg = format!("@workgroup_size({0}, {0}, 1)", cpu::WORKGROUP_SIZE);
    for (name, src) in [
        ("warp_step", gpu::WARP_STEP_WGSL),
        ("gradient_step", gpu::GRADIENT_STEP_WGSL),
        ("horn_schunck_step", gpu::HORN_SCHUNCK_STEP_WGSL),
        ("downsample_step", gpu::DOWNSAMPLE_STEP_WGSL),
        ("upsample_flow_step", gpu::UPSAMPLE_FLOW_STEP_WGSL),
    ] {
        assert!(src.contains(&wg), "{name}.wgsl does not use {wg}");
        assert!(src.contains("@group(0) @binding(0) var<uniform> params"), "{name}.wgsl: binding 0 must be the parameters");
        let storage = src.matches("var<storage").count() as u32;
        assert!(storage <= gpu::MAX_STORAGE_BUFFERS, "{name}.wgsl binds {storage} storage buffers");
    }
    assert_eq!(std::mem::size_of::<KernelParams>(), 32);
    assert_eq!(std::mem::size_of::<ResampleParams>(), 32);
}

#[test]
fn warp_step_matches_cpu() {
    let Some(ctx) = context("warp_step_matches_cpu") else { return };
    let mut rng = Rng(1);
    for split in [0.5f32, 0.0, 0.3] {
        let p = params(19, 13, 6, 3, split);
        let n_img = (p.faces * p.channels * p.width * p.height) as usize;
        let n_flow = (2 * p.faces * p.width * p.height) as usize;
        let img0 = rng.vec(n_img, -1.0, 1.0);
        let img1 = rng.vec(n_img, -1.0, 1.0);
        // Displacements up to 4 pixels, so samples also fall outside and get clamped.
        let flow = rng.vec(n_flow, -4.0, 4.0);
        let (g0, g1) = pollster::block_on(gpu::warp_step(&ctx, &p, &img0, &img1, &flow)).expect("gpu warp");
        let mut c0 = vec![0.0; n_img];
        let mut c1 = vec![0.0; n_img];
        for_pixels(&p, |x, y, f| {
            cpu::warp_step(&p, &img0, &flow, -split, &mut c0, x, y, f);
            cpu::warp_step(&p, &img1, &flow, 1.0 - split, &mut c1, x, y, f);
        });
        assert_close(&format!("warp img0 (split {split})"), &g0, &c0, KERNEL_TOL);
        assert_close(&format!("warp img1 (split {split})"), &g1, &c1, KERNEL_TOL);
    }
}

#[test]
fn gradient_step_matches_cpu() {
    let Some(ctx) = context("gradient_step_matches_cpu") else { return };
    let mut rng = Rng(2);
    let p = params(17, 11, 6, 4, 0.5);
    let n_img = (p.faces * p.channels * p.width * p.height) as usize;
    let n_flow = (2 * p.faces * p.width * p.height) as usize;
    let img0 = rng.vec(n_img, -1.0, 1.0);
    let img1 = rng.vec(n_img, -1.0, 1.0);
    let flow0 = rng.vec(n_flow, -2.0, 2.0);
    // A zero weight exercises the skipped channel.
    let weights = [1.0f32, 0.0, 0.5, 2.0];
    let g = pollster::block_on(gpu::gradient_step(&ctx, &p, &img0, &img1, &weights, &flow0)).expect("gpu gradient");
    let mut c = vec![0.0; (5 * p.faces * p.width * p.height) as usize];
    for_pixels(&p, |x, y, f| cpu::gradient_step(&p, &img0, &img1, &weights, &flow0, &mut c, x, y, f));
    assert_close("gradient (motion tensor)", &g, &c, KERNEL_TOL);
}

#[test]
fn horn_schunck_step_matches_cpu() {
    let Some(ctx) = context("horn_schunck_step_matches_cpu") else { return };
    let mut rng = Rng(3);
    for omega in [1.0f32, 1.6] {
        let mut p = params(21, 9, 6, 2, 0.5);
        p.omega = omega;
        let n_img = (p.faces * p.channels * p.width * p.height) as usize;
        let n_flow = (2 * p.faces * p.width * p.height) as usize;
        // A positive semi-definite motion tensor, as the solver sees it, from the CPU gradient kernel.
        let img0 = rng.vec(n_img, -1.0, 1.0);
        let img1 = rng.vec(n_img, -1.0, 1.0);
        let zero = vec![0.0; n_flow];
        let mut motion = vec![0.0; (5 * p.faces * p.width * p.height) as usize];
        for_pixels(&p, |x, y, f| cpu::gradient_step(&p, &img0, &img1, &[1.0, 0.7], &zero, &mut motion, x, y, f));
        let flow_in = rng.vec(n_flow, -3.0, 3.0);
        let g = pollster::block_on(gpu::horn_schunck_step(&ctx, &p, &motion, &flow_in)).expect("gpu jacobi");
        let mut c = vec![0.0; n_flow];
        for_pixels(&p, |x, y, f| cpu::horn_schunck_step(&p, &motion, &flow_in, &mut c, x, y, f));
        assert_close(&format!("horn_schunck_step (omega {omega})"), &g, &c, KERNEL_TOL);
    }
}

#[test]
fn resample_steps_match_cpu() {
    let Some(ctx) = context("resample_steps_match_cpu") else { return };
    let mut rng = Rng(4);
    // Odd sizes: the last row / column repeats when downsampling.
    let down = ResampleParams { src_width: 19, src_height: 13, dst_width: 10, dst_height: 7, planes: 18, _pad: [0; 3] };
    let src = rng.vec((down.planes * down.src_width * down.src_height) as usize, -1.0, 1.0);
    let g = pollster::block_on(gpu::downsample_step(&ctx, &down, &src)).expect("gpu downsample");
    let mut c = vec![0.0; (down.planes * down.dst_width * down.dst_height) as usize];
    for plane in 0..down.planes {
        for y in 0..down.dst_height {
            for x in 0..down.dst_width {
                cpu::downsample_step(&down, &src, &mut c, x, y, plane);
            }
        }
    }
    assert_close("downsample_step", &g, &c, KERNEL_TOL);

    let up = ResampleParams { src_width: 10, src_height: 7, dst_width: 19, dst_height: 13, planes: 12, _pad: [0; 3] };
    let flow = rng.vec((up.planes * up.src_width * up.src_height) as usize, -3.0, 3.0);
    let g = pollster::block_on(gpu::upsample_flow_step(&ctx, &up, &flow)).expect("gpu upsample");
    let mut c = vec![0.0; (up.planes * up.dst_width * up.dst_height) as usize];
    for plane in 0..up.planes {
        for y in 0..up.dst_height {
            for x in 0..up.dst_width {
                cpu::upsample_flow_step(&up, &flow, &mut c, x, y, plane);
            }
        }
    }
    assert_close("upsample_flow_step", &g, &c, KERNEL_TOL);
}

/// Smooth multi-channel images on `faces` faces; image 1 is image 0 displaced by a smooth field of up to
/// about 1.5 pixels, so the flow is non-trivial.
fn smooth_pair(width: u32, height: u32, faces: u32, channels: u32, seed: u64) -> (ImageStack, ImageStack) {
    let mut rng = Rng(seed);
    let n = (faces * channels * width * height) as usize;
    let mut d0 = vec![0.0f32; n];
    let mut d1 = vec![0.0f32; n];
    for f in 0..faces {
        for k in 0..channels {
            let (a, b, c, ph) = (rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4), rng.uniform(0.05, 0.2), rng.uniform(0.0, std::f32::consts::TAU));
            for y in 0..height {
                for x in 0..width {
                    let (xf, yf) = (x as f32, y as f32);
                    let dx = 1.5 * (0.07 * yf + f as f32).sin();
                    let dy = 1.0 * (0.05 * xf).cos();
                    let g = |x: f32, y: f32| (a * x + ph).sin() + (b * y).cos() + 0.5 * (c * (x + y)).sin();
                    let i = (((f * channels + k) * height + y) * width + x) as usize;
                    d0[i] = g(xf, yf);
                    d1[i] = g(xf - dx, yf - dy);
                }
            }
        }
    }
    let stack = |data| ImageStack { width, height, faces, channels, data };
    (stack(d0), stack(d1))
}

#[test]
fn solve_flow_gpu_matches_cpu() {
    let Some(ctx) = context("solve_flow_gpu_matches_cpu") else { return };
    let (img0, img1) = smooth_pair(30, 26, 6, 3, 5);
    let weights = [1.0f32, 0.5, 1.0];
    for (warps, split, omega, levels) in [(1usize, 0.5f32, 1.0f32, 3usize), (2, 0.0, 1.0, 2), (1, 0.5, 0.8, 1)] {
        let settings = SolveSettings { alpha2: 0.25, omega, iterations: 50, warps, pyramid_levels: levels, warp_split: split };
        let cpu_flow = solve_flow(&img0, &img1, &weights, &settings);
        let (gpu_flow, stats) = pollster::block_on(gpu::solve_flow_gpu_with_stats(&ctx, &img0, &img1, &weights, &settings)).expect("gpu solve");
        assert_close(&format!("solve_flow (warps {warps}, split {split}, omega {omega}, levels {levels})"), &gpu_flow, &cpu_flow, SOLVE_TOL);
        let (_, max_flow) = compare(&cpu_flow, &cpu_flow);
        assert!(max_flow > 0.1, "the test flow should be non-trivial (max {max_flow})");
        // Stats: one submission, only the final flow read back, Jacobi dispatches = warps x iterations.
        assert_eq!(stats.submissions, 1);
        assert_eq!(stats.bytes_downloaded, 4 * cpu_flow.len() as u64);
        assert_eq!(stats.levels.iter().map(|l| l.dispatches).sum::<u32>(), stats.dispatches);
        for l in &stats.levels {
            assert_eq!(l.jacobi_dispatches as usize, warps * settings.iterations);
        }
        let image_bytes = 2 * 4 * img0.data.len() as u64;
        assert!(stats.bytes_uploaded >= image_bytes && stats.bytes_uploaded < image_bytes + 1024, "uploaded {}", stats.bytes_uploaded);
    }
    // The blocking wrapper gives the same flow as the async call.
    let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 10, warps: 1, pyramid_levels: 2, warp_split: 0.5 };
    let a = gpu::solve_flow_gpu_blocking(&ctx, &img0, &img1, &weights, &settings).expect("blocking");
    let b = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &img1, &weights, &settings)).expect("async");
    assert_eq!(a, b, "two GPU runs of the same solve must agree bit for bit");
}

#[test]
fn invalid_inputs_are_errors() {
    let Some(ctx) = context("invalid_inputs_are_errors") else { return };
    let (img0, img1) = smooth_pair(16, 16, 6, 2, 6);
    let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 2, warps: 1, pyramid_levels: 1, warp_split: 0.5 };
    let short = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &img1, &[1.0], &settings));
    assert!(matches!(short, Err(Error::InvalidOption { name: "weights", .. })), "{short:?}");
    let (other, _) = smooth_pair(16, 12, 6, 2, 6);
    let mismatch = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &other, &[1.0, 1.0], &settings));
    assert!(matches!(mismatch, Err(Error::InvalidOption { name: "img1", .. })), "{mismatch:?}");
    let mut bad = img1.clone();
    bad.data.pop();
    let truncated = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &bad, &[1.0, 1.0], &settings));
    assert!(matches!(truncated, Err(Error::InvalidOption { .. })), "{truncated:?}");
    let p = params(4, 4, 1, 1, 0.5);
    let wrong = pollster::block_on(gpu::horn_schunck_step(&ctx, &p, &[0.0; 3], &[0.0; 32]));
    assert!(matches!(wrong, Err(Error::InvalidOption { name: "motion", .. })), "{wrong:?}");
}

/// A device on the default adapter with `limits`, wrapped with [`GpuContext::with_device`].
fn context_with_limits(test: &str, limits: wgpu::Limits) -> Option<GpuContext> {
    init_env();
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())) {
        Ok(a) => a,
        Err(e) => {
            println!("{test}: skipped, no GPU adapter: {e}");
            return None;
        }
    };
    let desc = wgpu::DeviceDescriptor { label: Some(test), required_limits: limits, ..Default::default() };
    match pollster::block_on(adapter.request_device(&desc)) {
        Ok((device, queue)) => Some(GpuContext::with_device(device, queue, adapter.get_info())),
        Err(e) => {
            println!("{test}: skipped, device request failed: {e}");
            None
        }
    }
}

#[test]
fn buffer_beyond_device_limits_is_a_gpu_error() {
    let mut limits = wgpu::Limits::downlevel_defaults();
    limits.max_storage_buffers_per_shader_stage = gpu::MAX_STORAGE_BUFFERS;
    limits.max_storage_buffer_binding_size = 1 << 20; // 1 MiB
    let Some(ctx) = context_with_limits("buffer_beyond_device_limits_is_a_gpu_error", limits) else { return };
    // The standard stack: 6 faces x 4 channels x 128 x 128 f32 = 1.5 MiB > 1 MiB.
    let (img0, img1) = smooth_pair(128, 128, 6, 4, 7);
    let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 1, warps: 1, pyramid_levels: 1, warp_split: 0.5 };
    let r = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &img1, &[1.0; 4], &settings));
    match r {
        Err(Error::Gpu(msg)) => {
            println!("expected error: {msg}");
            assert!(msg.contains("max_storage_buffer_binding_size"), "{msg}");
        }
        other => panic!("expected Error::Gpu, got {other:?}"),
    }
    // A stack that fits still works on the same context.
    let (s0, s1) = smooth_pair(32, 32, 6, 4, 7);
    let ok = pollster::block_on(gpu::solve_flow_gpu(&ctx, &s0, &s1, &[1.0; 4], &settings));
    assert!(ok.is_ok(), "{ok:?}");
}

#[test]
fn too_few_storage_buffers_is_a_gpu_error() {
    // downlevel_defaults allows 4 storage buffers per stage; the warp and gradient kernels need 5.
    let Some(ctx) = context_with_limits("too_few_storage_buffers_is_a_gpu_error", wgpu::Limits::downlevel_defaults()) else { return };
    let (img0, img1) = smooth_pair(16, 16, 6, 1, 8);
    let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 1, warps: 1, pyramid_levels: 1, warp_split: 0.5 };
    let r = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &img1, &[1.0], &settings));
    assert!(matches!(r, Err(Error::Gpu(_))), "{r:?}");
    println!("expected error: {}", r.unwrap_err());
}

#[test]
fn invalid_shader_and_pipeline_are_gpu_errors() {
    let Some(ctx) = context("invalid_shader_and_pipeline_are_gpu_errors") else { return };
    let syntax = pollster::block_on(ctx.create_compute_pipeline("broken", "@compute @workgroup_size(8) fn main( {", "main"));
    assert!(matches!(syntax, Err(Error::Gpu(_))), "{syntax:?}");
    println!("syntax error: {}", syntax.unwrap_err());
    let entry = pollster::block_on(ctx.create_compute_pipeline("no entry", gpu::DOWNSAMPLE_STEP_WGSL, "does_not_exist"));
    assert!(matches!(entry, Err(Error::Gpu(_))), "{entry:?}");
    println!("missing entry point: {}", entry.unwrap_err());
    // The context is still usable after caught errors.
    let p = ResampleParams { src_width: 4, src_height: 4, dst_width: 2, dst_height: 2, planes: 1, _pad: [0; 3] };
    let out = pollster::block_on(gpu::downsample_step(&ctx, &p, &[1.0; 16])).expect("downsample after errors");
    assert_eq!(out, vec![1.0; 4]);
    assert!(ctx.check_alive().is_ok());
}

#[test]
fn lost_device_is_a_gpu_error() {
    let Some(ctx) = context("lost_device_is_a_gpu_error") else { return };
    ctx.device().destroy();
    let (img0, img1) = smooth_pair(16, 16, 6, 1, 9);
    let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 1, warps: 1, pyramid_levels: 1, warp_split: 0.5 };
    let r = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &img1, &[1.0], &settings));
    assert!(matches!(r, Err(Error::Gpu(_))), "{r:?}");
    println!("expected error: {}", r.unwrap_err());
}


// ---- whole matches: the GPU flow wired into the pipeline (`pipeline::FlowEngine`) ----

use cubecorr::eval::{GroundTruth, HeatGeodesics, HeatOptions};
use cubecorr::evaluate::evaluate_forward_with;
use cubecorr::mesh::generate::sample_pair;
use cubecorr::pipeline::{match_prepared_with, prepare, FlowDevice, FlowEngine, MatchOptions, MatchResult, PreparedShape};
use cubecorr::Progress;

/// Small match options (levels 16/32/64, 60 eigenpairs, bandwidth 32), as tests/pipeline.rs: seconds per
/// match on lavapipe.
fn match_options() -> MatchOptions {
    MatchOptions { levels: vec![16, 32, 64], hks_eigenpairs: 60, bandwidth: 32, ..MatchOptions::default() }
}

/// The built-in sample pair (creature walk -> sit, identical connectivity), prepared once for all tests.
fn prepared_pair() -> &'static (PreparedShape, PreparedShape, HeatGeodesics) {
    static PAIR: std::sync::OnceLock<(PreparedShape, PreparedShape, HeatGeodesics)> = std::sync::OnceLock::new();
    PAIR.get_or_init(|| {
        let (a, b) = sample_pair();
        let o = match_options();
        let pa = prepare(&a, &o, &Progress::none()).expect("prepare source");
        let pb = prepare(&b, &o, &Progress::none()).expect("prepare target");
        let geo = HeatGeodesics::new(&pb.mesh, &HeatOptions::default()).expect("geodesics");
        (pa, pb, geo)
    })
}

fn mean_nge(r: &MatchResult) -> f64 {
    let (_, tgt, geo) = prepared_pair();
    let border = vec![false; r.forward.len()];
    evaluate_forward_with(&tgt.mesh, geo, &r.forward, &border, &GroundTruth::Identity, &Progress::none()).expect("evaluate").all.mean
}

fn cpu_match() -> &'static MatchResult {
    static CPU: std::sync::OnceLock<MatchResult> = std::sync::OnceLock::new();
    CPU.get_or_init(|| {
        let (a, b, _) = prepared_pair();
        let r = match_prepared_with(a, b, &match_options(), &mut FlowEngine::cpu(), &Progress::none()).expect("cpu match");
        assert_eq!(r.report.flow_device, "cpu");
        assert_eq!(r.report.flow_solves.0, 0);
        r
    })
}

/// Fraction of source vertices with the same nearest target vertex in both results.
fn same_vertices(a: &MatchResult, b: &MatchResult) -> f64 {
    a.forward_vertices.iter().zip(&b.forward_vertices).filter(|(x, y)| x == y).count() as f64 / a.forward_vertices.len() as f64
}

/// Asserts the parity the issue asks for: >= 99.5% same nearest vertex, mean NGE within 1e-3.
fn assert_match_parity(what: &str, gpu: &MatchResult, cpu: &MatchResult) {
    let same = same_vertices(gpu, cpu);
    let (eg, ec) = (mean_nge(gpu), mean_nge(cpu));
    println!("{what}: {:.2}% same nearest vertex, mean NGE gpu {eg:.5} / cpu {ec:.5} (difference {:.2e})", 100.0 * same, (eg - ec).abs());
    assert!(same >= 0.995, "{what}: only {:.2}% of source vertices have the same nearest vertex", 100.0 * same);
    assert!((eg - ec).abs() < 1e-3, "{what}: mean NGE differs by {}", (eg - ec).abs());
}

#[test]
fn whole_match_on_the_gpu_equals_the_cpu_match() {
    let Some(ctx) = context("whole_match_on_the_gpu_equals_the_cpu_match") else { return };
    let (a, b, _) = prepared_pair();
    let mut engine = FlowEngine::with_context(ctx, FlowDevice::Gpu);
    let t = std::time::Instant::now();
    let gpu = match_prepared_with(a, b, &match_options(), &mut engine, &Progress::none()).expect("gpu match");
    println!("GPU match in {:.2} s; report: device {}, adapter {:?}, solves {:?}, notices {:?}", t.elapsed().as_secs_f64(), gpu.report.flow_device, gpu.report.flow_adapter, gpu.report.flow_solves, gpu.report.flow_notices);
    assert_eq!(gpu.report.flow_device, "gpu");
    assert!(gpu.report.flow_solves.0 > 0 && gpu.report.flow_solves.1 == 0, "{:?}", gpu.report.flow_solves);
    assert!(gpu.report.flow_notices.is_empty(), "{:?}", gpu.report.flow_notices);
    assert!(gpu.report.flow_adapter.is_some());
    let cpu = cpu_match();
    assert_eq!(gpu.report.flow_solves.0, cpu.report.flow_solves.1, "the same number of solves on both devices");
    assert_match_parity("GPU vs CPU whole match", &gpu, cpu);
}

#[test]
fn auto_prefers_the_cpu_kernel_over_a_software_adapter() {
    let Some(ctx) = context("auto_prefers_the_cpu_kernel_over_a_software_adapter") else { return };
    let software = ctx.is_cpu_adapter();
    drop(ctx);
    let engine = FlowEngine::new_blocking(FlowDevice::Auto).expect("auto never fails");
    println!("auto: device {}, adapter {:?}, notices {:?}", engine.device(), engine.adapter_name(), engine.notices());
    if software {
        assert_eq!(engine.device(), "cpu");
        assert!(engine.notices().iter().any(|n| n.contains("software renderer")), "{:?}", engine.notices());
    } else {
        assert_eq!(engine.device(), "gpu");
    }
    // `gpu` takes any adapter, software ones included.
    let forced = FlowEngine::new_blocking(FlowDevice::Gpu).expect("an adapter exists");
    assert_eq!(forced.device(), "gpu");
    assert_eq!(FlowEngine::new_blocking(FlowDevice::Cpu).expect("cpu").device(), "cpu");
}

/// A context whose storage buffers are limited to `bytes` (the flow kernels' 5 storage buffers allowed).
fn small_buffer_context(test: &str, bytes: u64) -> Option<GpuContext> {
    let mut limits = wgpu::Limits::downlevel_defaults();
    limits.max_storage_buffers_per_shader_stage = gpu::MAX_STORAGE_BUFFERS;
    limits.max_storage_buffer_binding_size = bytes;
    context_with_limits(test, limits)
}

/// Level 64 needs 6 faces x 4 channels x 64^2 f32 = 393 216-byte image stacks; 200 000 bytes hold levels 16 and
/// 32 (the largest buffer there, the motion tensor, is 122 880 bytes), so the GPU fails at the first solve of
/// level 64, after every candidate's coarse levels ran on it.
const LIMIT_BELOW_LEVEL_64: u64 = 200_000;

#[test]
fn gpu_failure_mid_run_finishes_on_the_cpu_under_auto() {
    let Some(ctx) = small_buffer_context("gpu_failure_mid_run_finishes_on_the_cpu_under_auto", LIMIT_BELOW_LEVEL_64) else { return };
    let (a, b, _) = prepared_pair();
    let mut engine = FlowEngine::with_context(ctx, FlowDevice::Auto);
    let r = match_prepared_with(a, b, &match_options(), &mut engine, &Progress::none()).expect("the run completes on the CPU");
    println!("fallback: device {}, solves {:?}, notices {:?}", r.report.flow_device, r.report.flow_solves, r.report.flow_notices);
    assert_eq!(r.report.flow_device, "cpu");
    let (g, c) = r.report.flow_solves;
    assert!(g > 0 && c > 0, "solves (gpu, cpu) = {:?}: the GPU should run the coarse levels", r.report.flow_solves);
    assert_eq!(r.report.flow_notices.len(), 1, "{:?}", r.report.flow_notices);
    let notice = &r.report.flow_notices[0];
    assert!(notice.contains("finishes on the CPU") && notice.contains("max_storage_buffer_binding_size"), "{notice}");
    assert_eq!(engine.device(), "cpu", "the failed context is dropped");
    // Nothing lost: the same result as a CPU run (the failed solve was redone on the CPU from the same state).
    let cpu = cpu_match();
    assert_eq!(g + c, cpu.report.flow_solves.1);
    assert_match_parity("GPU-then-CPU (fallback) vs CPU whole match", &r, cpu);
}

#[test]
fn gpu_failure_mid_run_is_an_error_under_gpu() {
    let Some(ctx) = small_buffer_context("gpu_failure_mid_run_is_an_error_under_gpu", LIMIT_BELOW_LEVEL_64) else { return };
    let (a, b, _) = prepared_pair();
    let mut engine = FlowEngine::with_context(ctx, FlowDevice::Gpu);
    match match_prepared_with(a, b, &match_options(), &mut engine, &Progress::none()) {
        Err(Error::Gpu(msg)) => {
            println!("expected error: {msg}");
            assert!(msg.contains("max_storage_buffer_binding_size") && msg.contains("flow: gpu"), "{msg}");
        }
        other => panic!("expected Error::Gpu, got {:?}", other.map(|r| r.report.flow_solves)),
    }
}

#[test]
fn lost_device_before_the_run_falls_back_to_the_cpu() {
    let Some(ctx) = context("lost_device_before_the_run_falls_back_to_the_cpu") else { return };
    ctx.device().destroy();
    let (a, b, _) = prepared_pair();
    let o = MatchOptions { levels: vec![16, 32], ..match_options() };
    let mut engine = FlowEngine::with_context(ctx, FlowDevice::Auto);
    let r = match_prepared_with(a, b, &o, &mut engine, &Progress::none()).expect("the run completes on the CPU");
    println!("lost device: device {}, solves {:?}, notices {:?}", r.report.flow_device, r.report.flow_solves, r.report.flow_notices);
    assert_eq!(r.report.flow_device, "cpu");
    assert_eq!(r.report.flow_solves.0, 0);
    assert!(r.report.flow_notices.iter().any(|n| n.contains("failed after 0 solves")), "{:?}", r.report.flow_notices);
    // The same as a CPU run of the same options.
    let cpu = match_prepared_with(a, b, &o, &mut FlowEngine::cpu(), &Progress::none()).expect("cpu");
    assert_eq!(r.forward_vertices, cpu.forward_vertices);
}
