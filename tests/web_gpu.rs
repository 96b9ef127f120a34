//! The WebGPU flow in headless Chromium (wasm-bindgen-test, async): `cargo test --target
//! wasm32-unknown-unknown --test web_gpu` (scripts/test.sh; WebGPU needs `--enable-unsafe-webgpu`, in
//! webdriver.json, and gives the SwiftShader adapter without a GPU).
//!
//! - the GPU flow solve equals the CPU one on a generated 6-face, 3-channel input: max |gpu - cpu| <=
//!   1e-4 x (max |flow| + 1), as tests/gpu.rs (f32 on both sides; the GPU may fuse multiply-adds and
//!   divide with 2.5 ulp);
//! - a whole match of a small generated creature pair through the async pipeline (`pipeline::run_async`, the
//!   path of `matchMeshesAsync`) with `flow: gpu` and `flow: cpu`: the same nearest vertex for >= 99.5% of
//!   source vertices, mean NGE (heat-method geodesics, identity ground truth) differing by < 1e-3.
//!
//! Each test skips with a printed message when `navigator.gpu` gives no adapter.
#![cfg(all(target_arch = "wasm32", feature = "gpu"))]

use cubecorr::eval::GroundTruth;
use cubecorr::evaluate::evaluate_forward;
use cubecorr::mesh::generate::{creature, pose, CreatureParams, Pose};
use cubecorr::optical_flow::gpu::{solve_flow_gpu_with_stats, GpuContext};
use cubecorr::optical_flow::{solve_flow, ImageStack, SolveSettings};
use cubecorr::pipeline::{run_async, FlowDevice, MatchOptions, MatchResult};
use cubecorr::{Progress, TriMesh};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

const SOLVE_TOL: f32 = 1e-4;

async fn context(test: &str) -> Option<GpuContext> {
    match GpuContext::new().await {
        Ok(ctx) => {
            console_log!("{test}: adapter '{}' ({:?})", ctx.adapter_name(), ctx.adapter_info().device_type);
            Some(ctx)
        }
        Err(e) => {
            console_log!("{test}: skipped, no WebGPU adapter: {e}");
            None
        }
    }
}

/// Smooth multi-channel images on `faces` faces; image 1 is image 0 displaced by a smooth field of up to
/// about 1.5 pixels (deterministic: no randomness).
fn smooth_pair(width: u32, height: u32, faces: u32, channels: u32) -> (ImageStack, ImageStack) {
    let n = (faces * channels * width * height) as usize;
    let (mut d0, mut d1) = (vec![0.0f32; n], vec![0.0f32; n]);
    for f in 0..faces {
        for k in 0..channels {
            let (a, b, c) = (0.13 + 0.04 * k as f32, 0.21 + 0.03 * f as f32, 0.07 + 0.01 * (f + k) as f32);
            for y in 0..height {
                for x in 0..width {
                    let (xf, yf) = (x as f32, y as f32);
                    let (dx, dy) = (1.5 * (0.07 * yf + f as f32).sin(), (0.05 * xf).cos());
                    let g = |x: f32, y: f32| (a * x + k as f32).sin() + (b * y).cos() + 0.5 * (c * (x + y)).sin();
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

#[wasm_bindgen_test]
async fn gpu_flow_equals_cpu_flow_in_the_browser() {
    let Some(ctx) = context("gpu_flow_equals_cpu_flow_in_the_browser").await else { return };
    let (img0, img1) = smooth_pair(30, 26, 6, 3);
    let weights = [1.0f32, 0.5, 1.0];
    for (warps, split, levels) in [(1usize, 0.5f32, 3usize), (2, 0.0, 2)] {
        let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 50, warps, pyramid_levels: levels, warp_split: split };
        let cpu = solve_flow(&img0, &img1, &weights, &settings);
        let (gpu, stats) = solve_flow_gpu_with_stats(&ctx, &img0, &img1, &weights, &settings).await.expect("GPU solve");
        assert_eq!(gpu.len(), cpu.len());
        let diff = gpu.iter().zip(&cpu).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        let scale = cpu.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        console_log!("solve (warps {warps}, split {split}, levels {levels}): max |gpu - cpu| = {diff:.3e}, max |flow| = {scale:.3}, {} dispatches", stats.dispatches);
        assert!(gpu.iter().all(|v| v.is_finite()));
        assert!(scale > 0.1, "the test flow should be non-trivial");
        assert!(diff <= SOLVE_TOL * (scale + 1.0), "max |gpu - cpu| = {diff:e}");
    }
}

/// A small creature pair (walk -> sit, same connectivity) and options that keep a match within seconds.
fn small_pair() -> (TriMesh, TriMesh, MatchOptions) {
    let params = CreatureParams::default();
    let rest = creature(&params, 40);
    let o = MatchOptions { levels: vec![16, 32, 64], hks_eigenpairs: 60, bandwidth: 32, ..MatchOptions::default() };
    (pose(&rest, &params, &Pose::walk()), pose(&rest, &params, &Pose::sit()), o)
}

fn mean_nge(target: &TriMesh, r: &MatchResult) -> f64 {
    let border = vec![false; r.forward.len()];
    evaluate_forward(target, &r.forward, &border, &GroundTruth::Identity, &Progress::none()).expect("evaluate").all.mean
}

#[wasm_bindgen_test]
async fn whole_match_on_webgpu_equals_the_cpu_match() {
    if context("whole_match_on_webgpu_equals_the_cpu_match").await.is_none() {
        return;
    }
    let (a, b, o) = small_pair();
    let gpu = run_async(&a, &b, &MatchOptions { flow: FlowDevice::Gpu, ..o.clone() }, &Progress::none()).await.expect("GPU match");
    let cpu = run_async(&a, &b, &MatchOptions { flow: FlowDevice::Cpu, ..o }, &Progress::none()).await.expect("CPU match");
    console_log!(
        "{} vertices; GPU run: device {}, adapter {:?}, solves {:?}, notices {:?}",
        a.vertex_count(),
        gpu.report.flow_device,
        gpu.report.flow_adapter,
        gpu.report.flow_solves,
        gpu.report.flow_notices
    );
    assert_eq!(gpu.report.flow_device, "gpu");
    assert_eq!(gpu.report.flow_solves.1, 0);
    assert_eq!(cpu.report.flow_device, "cpu");
    let same = gpu.forward_vertices.iter().zip(&cpu.forward_vertices).filter(|(x, y)| x == y).count() as f64 / a.vertex_count() as f64;
    let (eg, ec) = (mean_nge(&b, &gpu), mean_nge(&b, &cpu));
    console_log!("GPU vs CPU: {:.2}% same nearest vertex, mean NGE {eg:.5} / {ec:.5}", 100.0 * same);
    assert!(same >= 0.995, "only {:.2}% same nearest vertex", 100.0 * same);
    assert!((eg - ec).abs() < 1e-3, "mean NGE differs by {}", (eg - ec).abs());
}

#[wasm_bindgen_test]
async fn sync_entry_refuses_flow_gpu_and_runs_auto_on_the_cpu() {
    let (a, b, o) = small_pair();
    let o = MatchOptions { levels: vec![16], solves_per_level: 2, ..o };
    match cubecorr::pipeline::run(&a, &b, &MatchOptions { flow: FlowDevice::Gpu, ..o.clone() }, &Progress::none()) {
        Err(cubecorr::Error::Gpu(msg)) => assert!(msg.contains("async"), "{msg}"),
        other => panic!("expected Error::Gpu, got {:?}", other.map(|r| r.report.flow_device)),
    }
    let r = cubecorr::pipeline::run(&a, &b, &o, &Progress::none()).expect("auto on the CPU");
    assert_eq!(r.report.flow_device, "cpu");
    assert!(r.report.flow_notices.iter().any(|n| n.contains("async")), "{:?}", r.report.flow_notices);
}

#[wasm_bindgen_test]
async fn async_match_cancels_through_progress() {
    let (a, b, o) = small_pair();
    let stop = |stage: &str, _f: f64| stage != "optical_flow";
    let r = run_async(&a, &b, &MatchOptions { flow: FlowDevice::Gpu, levels: vec![16], ..o }, &Progress::new(&stop)).await;
    match r {
        Err(cubecorr::Error::Cancelled) => {}
        // Without an adapter `flow: gpu` fails first, before any stage.
        Err(cubecorr::Error::Gpu(msg)) => console_log!("async_match_cancels_through_progress: no adapter ({msg})"),
        other => panic!("expected Error::Cancelled, got {:?}", other.map(|r| r.report.flow_device)),
    }
}
