//! Spectral refinement laboratory: ZoomOut (Melzi et al. 2019) on the pipeline's vertex maps.
//!
//! `cargo run --release --example zoomout_lab` with `PAIRS` (as candidate_lab: `cat-01:cat-05` Sumner,
//! `david0:david1` TOSCA-5k, `creature-walk:creature-sit` the built-in samples, `creature-walk@200:creature-sit@200`
//! the generated creature at resolution 200), `K` (largest basis size, default 100), `K0` (first, default 20),
//! `STEP` (default 10), `W` (anchor weight, default 0), `BRUTE` (brute-force search without anchors instead of
//! the library), `LUMPED` (lumped mass in the functional map), `NOEVAL` (timings only: no geodesic evaluation, for large meshes), `PASSES=2` (a second pass anchored where the first put each vertex). Prints the NGE of the pipeline's maps without
//! the refinement and of the refined vertex map, and the time of the refinement.

use std::time::Instant;

use cubecorr::eval::{evaluate_point_map, evaluate_vertex_map, summarize, HeatGeodesics, HeatOptions};
use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::operators::{lumped_mass, MassKind};
use cubecorr::refine::{SpectralBasis, ZoomOutOptions};
use cubecorr::pipeline::{match_prepared, MatchOptions};
use cubecorr::{Progress, TriMesh};

mod common;
use common::{load_prepared, truth};

/// Row-major n x k basis.
fn basis(mesh: &TriMesh, k: usize) -> (Vec<f64>, Vec<f64>, usize) {
    let solver = HksSolver::new(mesh, &HksOptions { k, ..HksOptions::default() }, &Progress::none()).unwrap();
    let p = solver.eigenpairs();
    let n = p.n;
    let kk = p.len();
    let mut rows = vec![0.0; n * kk];
    for i in 0..kk {
        for v in 0..n {
            rows[v * kk + i] = p.vector(i)[v];
        }
    }
    let (m1, _) = mesh.normalized_unit_area();
    (rows, lumped_mass(&m1), kk)
}

fn lib_basis(mesh: &TriMesh, k: usize) -> SpectralBasis {
    let solver = HksSolver::new(mesh, &HksOptions { k, ..HksOptions::default() }, &Progress::none()).unwrap();
    let (m1, _) = mesh.normalized_unit_area();
    let kind = if std::env::var("LUMPED").is_ok() { MassKind::Lumped } else { MassKind::Consistent };
    SpectralBasis::new(solver.eigenpairs(), &m1, kind)
}

#[allow(clippy::too_many_arguments)]
fn zoomout(phis: &[f64], ms: &[f64], ks: usize, phit: &[f64], kt: usize, map: &[usize], k0: usize, k1: usize, step: usize) -> Vec<usize> {
    let ns = map.len();
    let nt = phit.len() / kt;
    let mut map = map.to_vec();
    let mut k = k0;
    loop {
        // C (k x k): C[a][b] = sum_i m_i phis[i][a] phit[T(i)][b]
        let mut c = vec![0.0; k * k];
        for i in 0..ns {
            let rs = &phis[i * ks..i * ks + k];
            let rt = &phit[map[i] * kt..map[i] * kt + k];
            for a in 0..k {
                let w = ms[i] * rs[a];
                for b in 0..k {
                    c[a * k + b] += w * rt[b];
                }
            }
        }
        // embedding of source rows: e_i = phis_i C
        let mut e = vec![0.0; ns * k];
        for i in 0..ns {
            for a in 0..k {
                let s = phis[i * ks + a];
                for b in 0..k {
                    e[i * k + b] += s * c[a * k + b];
                }
            }
        }
        let tn: Vec<f64> = (0..nt).map(|j| phit[j * kt..j * kt + k].iter().map(|x| x * x).sum()).collect();
        let chunk = ns.div_ceil(2);
        std::thread::scope(|sc| {
            for (ci, part) in map.chunks_mut(chunk).enumerate() {
                let (e, tn) = (&e, &tn);
                sc.spawn(move || {
                    for (o, m) in part.iter_mut().enumerate() {
                        let i = ci * chunk + o;
                        let q = &e[i * k..i * k + k];
                        let mut best = (f64::INFINITY, 0);
                        for j in 0..nt {
                            let r = &phit[j * kt..j * kt + k];
                            let d: f64 = tn[j] - 2.0 * q.iter().zip(r).map(|(x, y)| x * y).sum::<f64>();
                            if d < best.0 {
                                best = (d, j);
                            }
                        }
                        *m = best.1;
                    }
                });
            }
        });
        if k >= k1 {
            break;
        }
        k = (k + step).min(k1);
    }
    map
}

fn main() {
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "cat-01:cat-05".into());
    let env = |n: &str, d: usize| std::env::var(n).ok().and_then(|s| s.parse().ok()).unwrap_or(d);
    let (k1, k0, step) = (env("K", 100), env("K0", 20), env("STEP", 10));
    let opts = MatchOptions { refinement: cubecorr::pipeline::Refinement::None, ..MatchOptions::default() };
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let Some((ms, mt, src, tgt)) = load_prepared(a, b, &opts) else { continue };
        let t_start = Instant::now();
        let result = match_prepared(&src, &tgt, &opts, &Progress::none()).unwrap();
        let gt = truth(a, b);
        let geo = HeatGeodesics::new(&mt, &HeatOptions::default()).unwrap();
        let t_match = t_start.elapsed().as_secs_f64();
        println!("{a} -> {b}: {} -> {} vertices, match_prepared {t_match:.1} s", ms.vertex_count(), mt.vertex_count());
        let noeval = std::env::var("NOEVAL").is_ok();
        let nge = |map: &[usize]| {
            if noeval {
                summarize(&[])
            } else {
                summarize(&evaluate_vertex_map(&mt, &geo, map, &gt, &Progress::none()).unwrap().errors)
            }
        };
        let before = nge(&result.forward_vertices);
        let t0 = Instant::now();
        let (phis, mass_s, ks) = basis(&ms, k1);
        let (phit, _, kt) = basis(&mt, k1);
        let t_basis = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let refined = if std::env::var("BRUTE").is_ok() {
            zoomout(&phis, &mass_s, ks, &phit, kt, &result.forward_vertices, k0, k1.min(ks).min(kt), step)
        } else {
            let bs = lib_basis(&ms, k1);
            let bt = lib_basis(&mt, k1);
            let zo = ZoomOutOptions { k_start: k0, k_end: k1, step, anchor_weight: std::env::var("W").ok().and_then(|s| s.parse().ok()).unwrap_or(0.0), ..ZoomOutOptions::default() };
            let tz = Instant::now();
            let r = cubecorr::refine::zoomout(&bs, &bt, &result.forward_vertices, Some(cubecorr::refine::Anchors { source: &result.source_sphere, target: &result.target_sphere }), &zo, &Progress::none(), "zoomout").unwrap();
            println!("  zoomout alone {:.2} s", tz.elapsed().as_secs_f64());
            // PASSES=2: a second pass from the refined map, anchored where the first pass put each vertex
            let r = if std::env::var("PASSES").is_ok_and(|v| v == "2") {
                let moved: Vec<cubecorr::math::Vec3> = r.vertices.iter().map(|&j| result.target_sphere[j]).collect();
                cubecorr::refine::zoomout(&bs, &bt, &r.vertices, Some(cubecorr::refine::Anchors { source: &moved, target: &result.target_sphere }), &zo, &Progress::none(), "zoomout").unwrap()
            } else {
                r
            };
            let pts = cubecorr::refine::vertex_points(&r.vertices, &mt);
            let point_nge = |p: &[cubecorr::nearest_point::SurfacePoint]| {
                if noeval {
                    summarize(&[])
                } else {
                    summarize(&evaluate_point_map(&mt, &geo, p, &gt, &Progress::none()).unwrap().errors)
                }
            };
            let (pe, pb) = (point_nge(&pts), point_nge(&result.forward));
            println!("  points: pipeline mean {:.4} p95 {:.4} p99 {:.4} | refined mean {:.4} p95 {:.4} p99 {:.4} | changed {:.3}", pb.mean, pb.p95, pb.p99, pe.mean, pe.p95, pe.p99, r.changed);
            r.vertices
        };
        let t_zo = t1.elapsed().as_secs_f64();
        let after = nge(&refined);
        println!(
            "{a} -> {b}: before mean {:.4} p95 {:.4} p99 {:.4} | zoomout {k0}..{k1}/{step}: mean {:.4} p95 {:.4} p99 {:.4} | basis {t_basis:.2} s zoomout {t_zo:.2} s",
            before.mean, before.p95, before.p99, after.mean, after.p95, after.p99
        );
    }
}
