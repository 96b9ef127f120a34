//! CPU vs GPU Horn-Schunck flow solve (`solve_flow` vs `solve_flow_gpu`), one registration level = one call.
//!
//! `cargo bench --bench gpu_flow [-- --runs N --sizes 32,64,128 --match-runs M --match-levels 16,32,64,128]`
//!
//! For each face size: 6 faces x 4 channels, the registration's default settings (alpha 0.5, 50 Jacobi
//! iterations, 1 warp, 2 pyramid levels, symmetric warp), wall time of the CPU solve (rayon over faces when
//! the `parallel` feature is on) and of the GPU solve (after one warm-up call that compiles the pipelines;
//! median of the runs), the GPU's dispatches per pyramid level, and the bytes moved between host and GPU. A
//! second GPU timing with 0 Jacobi iterations separates the per-iteration cost, which is dispatch work only
//! (no transfers).
//!
//! Then a whole match (`pipeline::match_prepared_with`) of the built-in sample pair (creature walk -> sit,
//! default `MatchOptions`, levels `--match-levels`, both shapes prepared once) with the flow on the CPU kernel
//! and on the GPU context (forced, `FlowDevice::Gpu`; one context for all runs): wall time (median of
//! `--match-runs`, default 3; 0 skips), the flow solves per device, and the parity figures (same nearest
//! vertex, mean NGE with identity ground truth).

use std::time::Instant;

use cubecorr::optical_flow::gpu::{self, GpuContext};
use cubecorr::optical_flow::{solve_flow, ImageStack, SolveSettings};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Smooth 4-channel images on 6 faces; image 1 is image 0 displaced by up to ~1.5 pixels.
fn pair(n: u32) -> (ImageStack, ImageStack) {
    let (faces, channels) = (6u32, 4u32);
    let len = (faces * channels * n * n) as usize;
    let mut d0 = vec![0.0f32; len];
    let mut d1 = vec![0.0f32; len];
    let s = 32.0 / n as f32;
    for f in 0..faces {
        for k in 0..channels {
            let (a, b) = (0.15 + 0.05 * k as f32, 0.2 + 0.03 * f as f32);
            for y in 0..n {
                for x in 0..n {
                    let (xf, yf) = (x as f32 * s, y as f32 * s);
                    let g = |x: f32, y: f32| (a * x).sin() + (b * y + k as f32).cos() + 0.5 * (0.1 * (x + y)).sin();
                    let (dx, dy) = (1.5 * s * (0.07 * yf).sin(), s * (0.05 * xf).cos());
                    let i = (((f * channels + k) * n + y) * n + x) as usize;
                    d0[i] = g(xf, yf);
                    d1[i] = g(xf - dx, yf - dy);
                }
            }
        }
    }
    let st = |data| ImageStack { width: n, height: n, faces, channels, data };
    (st(d0), st(d1))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut runs = 5usize;
    let mut sizes = vec![32u32, 64, 128];
    let mut match_runs = 3usize;
    let mut match_levels: Option<Vec<usize>> = None;
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--runs" if i + 1 < args.len() => {
                runs = args[i + 1].parse().unwrap_or(runs).max(1);
                i += 1;
            }
            "--match-runs" if i + 1 < args.len() => {
                match_runs = args[i + 1].parse().unwrap_or(match_runs);
                i += 1;
            }
            "--match-levels" if i + 1 < args.len() => {
                let parsed: Vec<usize> = args[i + 1].split(',').filter_map(|s| s.trim().parse().ok()).collect();
                if !parsed.is_empty() {
                    match_levels = Some(parsed);
                }
                i += 1;
            }
            "--sizes" if i + 1 < args.len() => {
                let parsed: Vec<u32> = args[i + 1].split(',').filter_map(|s| s.trim().parse().ok()).filter(|&n| n > 0).collect();
                if !parsed.is_empty() {
                    sizes = parsed;
                }
                i += 1;
            }
            _ => {}
        }
        i += 1;
    }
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
    let ctx = match GpuContext::new_blocking() {
        Ok(c) => c,
        Err(e) => {
            println!("gpu_flow: no usable GPU adapter, nothing to compare: {e}");
            return;
        }
    };
    let info = ctx.adapter_info();
    println!("adapter: {} ({:?}, {:?}, driver {} {})", info.name, info.backend, info.device_type, info.driver, info.driver_info);
    println!("cpu: {} threads available, parallel feature {}", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1), cfg!(feature = "parallel"));
    println!("runs per figure: {runs} (median)");
    let weights = [1.0f32; 4];
    let settings = SolveSettings { alpha2: 0.25, omega: 1.0, iterations: 50, warps: 1, pyramid_levels: 2, warp_split: 0.5 };
    let no_iter = SolveSettings { iterations: 0, ..settings.clone() };
    for &n in &sizes {
        let (img0, img1) = pair(n);
        let cpu_ms = median(
            (0..runs)
                .map(|_| {
                    let t = Instant::now();
                    std::hint::black_box(solve_flow(&img0, &img1, &weights, &settings));
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        );
        let cpu0_ms = median(
            (0..runs)
                .map(|_| {
                    let t = Instant::now();
                    std::hint::black_box(solve_flow(&img0, &img1, &weights, &no_iter));
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        );
        let t = Instant::now();
        let warm = pollster::block_on(gpu::solve_flow_gpu_with_stats(&ctx, &img0, &img1, &weights, &settings));
        let first_ms = t.elapsed().as_secs_f64() * 1e3;
        let (flow, stats) = match warm {
            Ok(r) => r,
            Err(e) => {
                println!("{n}x{n}: GPU solve failed: {e}");
                continue;
            }
        };
        let time_gpu = |s: &SolveSettings| {
            median(
                (0..runs)
                    .map(|_| {
                        let t = Instant::now();
                        let r = pollster::block_on(gpu::solve_flow_gpu(&ctx, &img0, &img1, &weights, s));
                        std::hint::black_box(r.ok());
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .collect(),
            )
        };
        let gpu_ms = time_gpu(&settings);
        let gpu0_ms = time_gpu(&no_iter);
        let cpu_flow = solve_flow(&img0, &img1, &weights, &settings);
        let diff = flow.iter().zip(&cpu_flow).fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        let iters: usize = stats.levels.iter().map(|l| l.jacobi_dispatches as usize).sum();
        println!();
        println!("faces 6 x {n} x {n}, 4 channels, {} pyramid levels, {} Jacobi iterations in all", stats.levels.len(), iters);
        println!("  cpu solve_flow        {cpu_ms:9.2} ms   (0 iterations: {cpu0_ms:8.2} ms; per iteration {:.3} ms)", (cpu_ms - cpu0_ms) / iters.max(1) as f64);
        println!(
            "  gpu solve_flow_gpu    {gpu_ms:9.2} ms   (0 iterations: {gpu0_ms:8.2} ms; per iteration {:.3} ms; first call incl. pipeline compile {first_ms:.2} ms)",
            (gpu_ms - gpu0_ms) / iters.max(1) as f64
        );
        println!("  gpu / cpu             {:9.2}x", gpu_ms / cpu_ms);
        println!("  max |gpu - cpu| flow  {diff:.3e} px");
        println!(
            "  dispatches {} in {} submission; uploaded {} bytes (2 images + weights + params), downloaded {} bytes (final flow)",
            stats.dispatches, stats.submissions, stats.bytes_uploaded, stats.bytes_downloaded
        );
        for (l, s) in stats.levels.iter().enumerate() {
            println!(
                "    level {l} ({} x {}): {} dispatches, of which {} Jacobi (1 per iteration, all faces); other: {}",
                s.width,
                s.height,
                s.dispatches,
                s.jacobi_dispatches,
                s.dispatches - s.jacobi_dispatches
            );
        }
    }
    if match_runs > 0 {
        whole_match(ctx, match_runs, match_levels);
    }
}

/// Whole match of the sample pair, CPU kernel vs GPU context.
fn whole_match(ctx: GpuContext, runs: usize, levels: Option<Vec<usize>>) {
    use cubecorr::eval::GroundTruth;
    use cubecorr::evaluate::evaluate_forward;
    use cubecorr::mesh::generate::sample_pair;
    use cubecorr::pipeline::{match_prepared_with, prepare, FlowDevice, FlowEngine, MatchOptions, MatchResult};
    use cubecorr::Progress;

    let (a, b) = sample_pair();
    let mut o = MatchOptions::default();
    if let Some(l) = levels {
        o.levels = l;
    }
    let prep = |m| prepare(m, &o, &Progress::none());
    let (pa, pb) = match (prep(&a), prep(&b)) {
        (Ok(pa), Ok(pb)) => (pa, pb),
        (Err(e), _) | (_, Err(e)) => {
            println!("whole match: prepare failed: {e}");
            return;
        }
    };
    println!();
    println!("whole match: sample pair (creature walk -> sit, {} vertices), levels {:?}, default options otherwise", a.vertex_count(), o.levels);
    let adapter = ctx.adapter_name().to_string();
    let mut engines = [("cpu", FlowEngine::cpu()), ("gpu", FlowEngine::with_context(ctx, FlowDevice::Gpu))];
    let mut results: Vec<MatchResult> = Vec::new();
    for (name, engine) in engines.iter_mut() {
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let t = Instant::now();
            match match_prepared_with(&pa, &pb, &o, engine, &Progress::none()) {
                Ok(r) => last = Some(r),
                Err(e) => {
                    println!("  {name}: match failed: {e}");
                    break;
                }
            }
            times.push(t.elapsed().as_secs_f64());
        }
        let Some(r) = last else { continue };
        let reg = r.report.stage_seconds.iter().find(|(s, _)| s == "registration").map(|(_, s)| *s).unwrap_or(f64::NAN);
        println!(
            "  flow {name}: match {:.3} s (median of {}; registration stage {reg:.3} s), device {}, solves (gpu, cpu) {:?}{}",
            median(times.clone()),
            times.len(),
            r.report.flow_device,
            r.report.flow_solves,
            if *name == "gpu" { format!(", adapter {adapter}") } else { String::new() }
        );
        results.push(r);
    }
    if let [c, g] = &results[..] {
        let same = c.forward_vertices.iter().zip(&g.forward_vertices).filter(|(x, y)| x == y).count() as f64 / c.forward_vertices.len() as f64;
        let nge = |r: &MatchResult| {
            evaluate_forward(&pb.mesh, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).map(|e| e.all.mean).unwrap_or(f64::NAN)
        };
        println!("  parity: {:.2}% same nearest vertex; mean NGE cpu {:.5}, gpu {:.5}", 100.0 * same, nge(c), nge(g));
    }
}
