//! Refinement laboratory: what limits the pipeline's refined maps on a pair with a vertex-to-vertex ground
//! truth (Sumner poses, the generated creature).
//!
//! `cargo run --release --example refine_lab` with `PAIRS` (default `cat-01:cat-05,lion-01:lion-05`), `K`
//! (eigenpairs of the larger bases, default 200), `OPTIONS` (MatchOptions JSON of the registration; the
//! refinement is always run here), `STEP`, `DESCENT` (ZoomOutOptions::step, descent_from of the larger
//! refinements; default the pipeline's step and exact), `TRUTH` (also start at the
//! ground truth), `ANCHOR_TRUTH` (also anchor on the ground truth: source vertex `i` at the target sphere's
//! vertex `i`, Sumner only), `PASSES` (a list: the library's re-anchored passes,
//! `ZoomOutOptions::reanchor_passes`, with `REW` and `RESTEP` as their weight and step), `REANCHOR` (that many
//! passes by hand, the backward map anchored on the forward one; `REW`, `RESTEP`, `REK_START`, `REK_END` of
//! every pass but the last, `REDESCENT`), `ONLY_K` (skip the 100-eigenpair basis). docs/registration.md
//! sections 17 and 19. Prints, for the pipeline's refinement (bidirectional
//! ZoomOut from the registration's nearest-vertex maps, anchored on the registered spheres) and for the
//! same refinement started at the ground truth (with and without anchors, with 100 and `K` eigenpairs), the
//! mean / p95 / p99 NGE and how the error is spread.

use cubecorr::eval::{evaluate_vertex_map, summarize, HeatGeodesics, HeatOptions};
use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::pipeline::{match_prepared, MatchOptions, Refinement};
use cubecorr::refine::{zoomout_pair, Anchors, SpectralBasis, ZoomOutOptions};
use cubecorr::{Progress, TriMesh};

mod common;
use common::{load_prepared, truth};

fn bases(mesh: &TriMesh, k: usize) -> SpectralBasis {
    let solver = HksSolver::new(mesh, &HksOptions { k, ..HksOptions::default() }, &Progress::none()).unwrap();
    let (m1, _) = mesh.normalized_unit_area();
    SpectralBasis::new(solver.eigenpairs(), &m1, HksOptions::default().mass)
}

fn main() {
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "cat-01:cat-05,lion-01:lion-05".into());
    let kbig: usize = std::env::var("K").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let base = MatchOptions::from_json(&std::env::var("OPTIONS").unwrap_or_else(|_| "{}".into())).expect("OPTIONS");
    let opts = MatchOptions { refinement: Refinement::None, ..base };
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let Some((ms, mt, src, tgt)) = load_prepared(a, b, &opts) else { continue };
        let result = match_prepared(&src, &tgt, &opts, &Progress::none()).unwrap();
        let gt = truth(a, b);
        let geo = HeatGeodesics::new(&mt, &HeatOptions::default()).unwrap();
        let errors = |map: &[usize]| evaluate_vertex_map(&mt, &geo, map, &gt, &Progress::none()).unwrap().errors;
        let line = |name: &str, map: &[usize]| {
            let e = errors(map);
            let s = summarize(&e);
            let exact = e.iter().filter(|&&x| x == 0.0).count() as f64 / e.len() as f64;
            let bins = [0.0125, 0.025, 0.05, 0.1, f64::INFINITY];
            let mut share = [0.0; 5];
            for &x in &e {
                let i = bins.iter().position(|&b| x < b).unwrap();
                share[i] += x;
            }
            let total: f64 = e.iter().sum();
            println!(
                "  {name:<28} mean {:.4} p95 {:.4} p99 {:.4} exact {:.3} | share of the mean <0.0125 {:.2} <0.025 {:.2} <0.05 {:.2} <0.1 {:.2} >=0.1 {:.2}",
                s.mean, s.p95, s.p99, exact, share[0] / total, share[1] / total, share[2] / total, share[3] / total, share[4] / total
            );
        };
        println!("{a} -> {b}");
        line("registration (no refinement)", &result.forward_vertices);
        let anchors = Anchors { source: &result.source_sphere, target: &result.target_sphere };
        let ident_f: Vec<usize> = (0..ms.vertex_count()).collect();
        let ident_b: Vec<usize> = (0..mt.vertex_count()).collect();
        let sizes: Vec<(usize, &str)> = if std::env::var("ONLY_K").is_ok() { vec![(kbig, "K")] } else { vec![(100, "100"), (kbig, "K")] };
        for (k, label) in sizes {
            let (bs, bt) = if k == 100 {
                let mass = HksOptions::default().mass;
                (SpectralBasis::new(&src.eigenpairs, &ms.normalized_unit_area().0, mass), SpectralBasis::new(&tgt.eigenpairs, &mt.normalized_unit_area().0, mass))
            } else {
                let t = std::time::Instant::now();
                let r = (bases(&ms, k), bases(&mt, k));
                println!("  ({k} eigenpairs of both: {:.2} s)", t.elapsed().as_secs_f64());
                r
            };
            let env = |n: &str, d: usize| std::env::var(n).ok().and_then(|s| s.parse().ok()).unwrap_or(d);
            let zo = ZoomOutOptions { k_end: k, step: env("STEP", opts.zoomout.step), descent_from: env("DESCENT", usize::MAX), ..opts.zoomout.clone() };
            let run = |f: &[usize], b: &[usize], w: f64| {
                let z = ZoomOutOptions { anchor_weight: w, ..zo.clone() };
                let t = std::time::Instant::now();
                let m = zoomout_pair(&bs, &bt, f, b, Some(anchors), None, &z, &Progress::none(), "z").unwrap().0.vertices;
                println!("  ({:.2} s)", t.elapsed().as_secs_f64());
                m
            };
            let w = opts.zoomout.anchor_weight;
            line(&format!("k {label}: refined"), &run(&result.forward_vertices, &result.backward_vertices, w));
            if std::env::var("ANCHOR_TRUTH").is_ok() {
                // Oracle: the anchors of the ground truth (source vertex i at the target sphere's point of its
                // true image), from the registration's maps and from the truth.
                let moved: Vec<_> = (0..ms.vertex_count()).map(|i| result.target_sphere[i]).collect();
                let oracle = Anchors { source: &moved, target: &result.target_sphere };
                let z = ZoomOutOptions { anchor_weight: w, reanchor_passes: 0, ..zo.clone() };
                let m = zoomout_pair(&bs, &bt, &result.forward_vertices, &result.backward_vertices, Some(oracle), None, &z, &Progress::none(), "z").unwrap().0.vertices;
                line(&format!("k {label}: truth anchors"), &m);
                let m = zoomout_pair(&bs, &bt, &ident_f, &ident_b, Some(oracle), None, &z, &Progress::none(), "z").unwrap().0.vertices;
                line(&format!("k {label}: truth anchors+start"), &m);
            }
            let passes: usize = env("REANCHOR", 0);
            if passes > 0 {
                let z0 = ZoomOutOptions { anchor_weight: w, reanchor_passes: 0, ..zo.clone() };
                let rew: f64 = std::env::var("REW").ok().and_then(|s| s.parse().ok()).unwrap_or(w);
                let z1 = ZoomOutOptions {
                    k_start: env("REK_START", zo.k_start).min(k),
                    descent_from: env("REDESCENT", zo.descent_from),
                    step: env("RESTEP", zo.step),
                    anchor_weight: rew,
                    ..z0.clone()
                };
                let z_mid = ZoomOutOptions { k_end: env("REK_END", z1.k_end), ..z1.clone() };
                let (mut f, mut b) = (result.forward_vertices.clone(), result.backward_vertices.clone());
                for p in 0..=passes {
                    let moved: Vec<_> = if p == 0 { result.source_sphere.clone() } else { (0..ms.vertex_count()).map(|i| result.target_sphere[f[i]]).collect() };
                    let a = Anchors { source: &moved, target: &result.target_sphere };
                    let t = std::time::Instant::now();
                    let (rf, rb) = zoomout_pair(&bs, &bt, &f, &b, Some(a), None, if p == 0 { &z0 } else if p == passes { &z1 } else { &z_mid }, &Progress::none(), "z").unwrap();
                    f = rf.vertices;
                    b = rb.vertices;
                    line(&format!("k {label}: reanchor pass {p} ({:.2} s)", t.elapsed().as_secs_f64()), &f);
                }
            }
            if let Ok(list) = std::env::var("PASSES") {
                // the library's re-anchored passes (ZoomOutOptions::reanchor_passes), symmetric anchors
                for passes in list.split(',').map(|p| p.parse::<usize>().expect("PASSES")) {
                    let z = ZoomOutOptions {
                        reanchor_passes: passes,
                        reanchor_step: env("RESTEP", zo.reanchor_step),
                        reanchor_weight: std::env::var("REW").ok().and_then(|s| s.parse().ok()).unwrap_or(zo.reanchor_weight),
                        ..zo.clone()
                    };
                    let t = std::time::Instant::now();
                    let m = zoomout_pair(&bs, &bt, &result.forward_vertices, &result.backward_vertices, Some(anchors), None, &z, &Progress::none(), "z").unwrap().0.vertices;
                    line(&format!("k {label}: {passes} passes ({:.2} s)", t.elapsed().as_secs_f64()), &m);
                }
            }
            if std::env::var("TRUTH").is_ok() {
                line(&format!("k {label}: from truth, w {w}"), &run(&ident_f, &ident_b, w));
                line(&format!("k {label}: from truth, w 0"), &run(&ident_f, &ident_b, 0.0));
            }
        }
    }
}
