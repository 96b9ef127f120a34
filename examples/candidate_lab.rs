//! Candidate laboratory: registers every rotation candidate of a pair through every level and prints, per
//! candidate, the selection criteria at the coarse selection levels and at the end, with the NGE of the map
//! it gives, to measure which criterion picks the right candidate.
//!
//! `cargo run --release --example candidate_lab` with `PAIRS` (comma-separated `a:b` TOSCA-5k names, e.g.
//! `david0:david1`; `cat-01:cat-05` style names are read from Sumner with the identity ground truth) and
//! `MATCH` (JSON `MatchOptions`, default `{}`). Further env: `ALL` (also pairs with one candidate),
//! `REALIGN` (also register again from the rigidly corrected rotation, as `MatchOptions::realign` does),
//! `EXT_R` / `EXT_CHANNEL` (extremity radius in sqrt(area), channel index; defaults as the pipeline),
//! `CURV_T` (smoothing time of the mean curvature, unit-area units, default 1e-3), `ZOOMOUT` (also the
//! spectral residual of ZoomOut from the coarse map, without anchors and with weight 20: `zres0`, `zres20`),
//! `ZDIST` (also the geodesic distortion `zdist` of the pipeline's refined maps from the coarse maps, their
//! NGE `znge`, and the Pearson correlations through the refined forward map of the finest HKS channel
//! `zdesc`, of every channel on average `zdescmean` and of the smoothed mean curvature `zcurv`), `COARSE_ONLY` (stop each candidate after the coarse levels: no final scores), `ORACLE` (one more candidate,
//! last: the least-squares rotation of the source sphere's ground-truth points onto the target sphere's, with
//! its angle to each alignment candidate), `HALF_TURNS` (three more candidates, before the oracle: the best
//! turned by 180 deg about the target's HKS-weighted principal axes, `align::half_turn_candidates`), `QUARTER_TURNS` (six more, after those: the best turned by +90 and -90 deg
//! about each of the same axes, in ascending order of eigenvalue). With `ZDIST`, `zsel` is the pipeline's own
//! selection score: `zcurv` through maps refined with `MatchOptions::selection_zoomout` instead of the default
//! refinement.
//!
//! Criteria: `sym` = symmetric signal residual; `dist` = geodesic distortion: mean
//! |d_S(a, b) - d_T(f(a), f(b))| over pairs of 64 farthest-point samples, each side normalised by the square
//! root of its area (f = nearest vertex on the registered target sphere; the pipeline's
//! `candidate_selection::geodesic_distortion`); `rigid curv` = the pipeline's half-turn gate
//! (`candidate_selection::rigid_signal_correlation` of the smoothed mean curvature, before registration); `curv` = area-weighted
//! correlation of the smoothed mean curvature with the target's pulled back through the map; `ext` = the
//! pipeline's extremity mismatch (`candidate_selection::extremity_mismatch`).

use std::time::Instant;

use cubecorr::align::{rotation_candidates_multi, AlignOptions};
use cubecorr::candidate_selection::{
    extremity_mismatch, farthest_point_samples, geodesic_distortion, pairwise_distances, rigid_signal_correlation, signal_correlation, signal_extremities, vertex_map_distortion,
    DISTORTION_SAMPLES,
    EXTREMITY_RADIUS,
};
use cubecorr::eval::{HeatGeodesics, HeatOptions};
use cubecorr::evaluate::evaluate_forward_with;
use cubecorr::math::Vec3;
use cubecorr::nearest_point::MeshLocator;
use cubecorr::optical_flow::Registrar;
use cubecorr::pipeline::{refined_vertex_map, MatchOptions};
use cubecorr::refine::{zoomout, Anchors, SpectralBasis, ZoomOutOptions};
use cubecorr::{Progress, TriMesh};

mod common;
use common::{load_prepared, truth};

/// Area-weighted correlation of `a` and `b` (weights `w`).
fn correlation(a: &[f64], b: &[f64], w: &[f64]) -> f64 {
    let sw: f64 = w.iter().sum();
    let ma = a.iter().zip(w).map(|(x, w)| x * w).sum::<f64>() / sw;
    let mb = b.iter().zip(w).map(|(x, w)| x * w).sum::<f64>() / sw;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..a.len() {
        let (x, y) = (a[i] - ma, b[i] - mb);
        sab += w[i] * x * y;
        saa += w[i] * x * x;
        sbb += w[i] * y * y;
    }
    sab / (saa * sbb).sqrt()
}

/// Mean squared spectral residual `|Phi_S[i] C - Phi_T[T(i)]|^2` over source vertices after ZoomOut from the
/// registrar's nearest-vertex map (anchor weight `w` on its spheres).
fn spectral_fit(r: &Registrar, bs: &SpectralBasis, bt: &SpectralBasis, mt: &TriMesh, w: f64) -> f64 {
    let loc = MeshLocator::new(r.tgt_positions(), &mt.faces);
    let fv: Vec<usize> = r.src_positions().iter().map(|p| loc.nearest_vertex(*p)).collect();
    let opts = ZoomOutOptions { anchor_weight: w, ..ZoomOutOptions::default() };
    let anchors = Anchors { source: r.src_positions(), target: r.tgt_positions() };
    let z = zoomout(bs, bt, &fv, Some(anchors), &opts, &Progress::none(), "zoomout").unwrap();
    let k = z.k;
    (0..bs.n)
        .map(|i| (0..k).map(|d| (z.embedding[i * k + d] - bt.rows[z.vertices[i] * bt.k + d]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / bs.n as f64
}

/// Geodesic distortion of the refined maps from the registrar's coarse maps: both nearest-vertex maps of the
/// registered spheres refined together by the pipeline's ZoomOut (`zoomout_pair`, default options), then
/// mean |d_S(a, b) - d_T(f(a), f(b))| over pairs of `samples` with `f` the refined forward vertex map (each
/// side in units of sqrt(its area)). Returns (distortion, refined forward map).
#[allow(clippy::too_many_arguments)]
fn refined_distortion(r: &Registrar, bs: &SpectralBasis, bt: &SpectralBasis, ms: &TriMesh, mt: &TriMesh, ds: &[Vec<f64>], samples: &[usize], geo_t: &HeatGeodesics) -> (f64, Vec<usize>) {
    let f = refined_vertex_map(r.src_positions(), ms, r.tgt_positions(), mt, bs, bt, &ZoomOutOptions::default()).unwrap();
    (vertex_map_distortion(ds, samples, &f, geo_t, mt.area().sqrt()).unwrap(), f)
}

fn main() {
    let curv_t: f64 = std::env::var("CURV_T").ok().and_then(|s| s.parse().ok()).unwrap_or(1e-3);
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "david0:david1".into());
    let opts = MatchOptions::from_json(&std::env::var("MATCH").unwrap_or_else(|_| "{}".into())).unwrap();
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let t0 = Instant::now();
        let Some((ms, mt, src, tgt)) = load_prepared(a, b, &opts) else { continue };
        let gt = truth(a, b);
        let mass = cubecorr::hks::HksOptions::default().mass;
        let bs = SpectralBasis::new(&src.eigenpairs, &ms.normalized_unit_area().0, mass);
        let bt = SpectralBasis::new(&tgt.eigenpairs, &mt.normalized_unit_area().0, mass);
        let geo_s = HeatGeodesics::new(&ms, &HeatOptions::default()).unwrap();
        let geo_t = HeatGeodesics::new(&mt, &HeatOptions::default()).unwrap();
        let samples = farthest_point_samples(&ms, DISTORTION_SAMPLES);
        let ds = pairwise_distances(&geo_s, &samples, ms.area().sqrt()).unwrap();
        let hs = cubecorr::operators::smoothed_mean_curvature(&ms, curv_t).unwrap();
        let ht = cubecorr::operators::smoothed_mean_curvature(&mt, curv_t).unwrap();
        let ws = cubecorr::operators::lumped_mass(&ms);
        let chan: usize = std::env::var("EXT_CHANNEL").ok().and_then(|s| s.parse().ok()).unwrap_or(src.channels.len() - 1);
        let ext_r: f64 = std::env::var("EXT_R").ok().and_then(|s| s.parse().ok()).unwrap_or(EXTREMITY_RADIUS);
        let ext_s = signal_extremities(&ms, &src.channels[chan], ext_r * ms.area().sqrt());
        let ext_t = signal_extremities(&mt, &tgt.channels[chan], ext_r * mt.area().sqrt());
        println!("extrema: source {} target {}", ext_s.len(), ext_t.len());
        let ext = |r: &Registrar| extremity_mismatch(&ms, r.src_positions(), &ext_s, &mt, r.tgt_positions(), &ext_t);
        let curv = |r: &Registrar| {
            let loc = MeshLocator::new(r.tgt_positions(), &mt.faces);
            let pulled: Vec<f64> = r
                .src_positions()
                .iter()
                .map(|p| {
                    let sp = loc.nearest_point(*p);
                    let f = mt.faces[sp.face];
                    (0..3).map(|k| sp.bary[k] * ht[f[k]]).sum()
                })
                .collect();
            correlation(&hs, &pulled, &ws)
        };
        let na = opts.align_channels.min(src.channels.len());
        let sa: Vec<&[f64]> = src.channels[..na].iter().map(|c| c.as_slice()).collect();
        let ta: Vec<&[f64]> = tgt.channels[..na].iter().map(|c| c.as_slice()).collect();
        let al = AlignOptions { bandwidth: opts.bandwidth, max_candidates: opts.max_candidates, ..AlignOptions::default() };
        let mut cands = rotation_candidates_multi(&src.sphere, &ms.faces, &sa, &tgt.sphere, &mt.faces, &ta, &al, &Progress::none()).unwrap();
        // HALF_TURNS: three more candidates, the best turned by 180 deg about each principal axis of the target
        // sphere weighted by its finest HKS channel (`align::half_turn_candidates`, none left out)
        if std::env::var("HALF_TURNS").is_ok() {
            let more = cubecorr::align::half_turn_candidates(&cands[0], &cands, &tgt.sphere, &tgt.channels[tgt.channels.len() - 1], 0.0);
            cands.extend(more);
        }
        // QUARTER_TURNS: six more candidates, the best turned by +90 and -90 deg about each of the same axes
        // (ascending eigenvalue, + before -)
        if std::env::var("QUARTER_TURNS").is_ok() {
            let signal = &tgt.channels[tgt.channels.len() - 1];
            let (values, _) = cubecorr::align::weighted_principal_axes(&tgt.sphere, signal);
            println!("weighted principal axes: eigenvalues {values:.1?}");
            let more = cubecorr::align::quarter_turn_candidates(&cands[0], &cands, &tgt.sphere, signal, 0.0);
            cands.extend(more);
        }
        // ORACLE: one more candidate, the rotation that best carries the source sphere's ground-truth points
        // onto the target sphere's (never available to the pipeline; shows whether the alignment missed it)
        if std::env::var("ORACLE").is_ok() {
            let (si, ti) = gt.resolve(ms.vertex_count(), mt.vertex_count()).unwrap();
            let a: Vec<Vec3> = si.iter().map(|&i| src.sphere[i]).collect();
            let b: Vec<Vec3> = ti.iter().map(|&i| tgt.sphere[i]).collect();
            let rot = cubecorr::align::least_squares_rotation(&a, &b);
            let residual = (a.iter().zip(&b).map(|(p, q)| (rot * *p - *q).length_squared()).sum::<f64>() / a.len() as f64).sqrt();
            for (ci, c) in cands.iter().enumerate() {
                println!(
                    "  oracle vs cand {ci}: {:.1} deg (oracle rms residual on the sphere {residual:.3})",
                    cubecorr::align::rotation_angle_between(rot, c.rotation).to_degrees()
                );
            }
            // the axis of the turn from the best candidate to the oracle, in the target sphere's frame, against
            // the principal axes of the target sphere weighted by its finest HKS channel
            let (axis, ang) = cubecorr::align::axis_angle(rot * cands[0].rotation.transpose());
            let (vals, axes) = cubecorr::align::weighted_principal_axes(&tgt.sphere, &tgt.channels[tgt.channels.len() - 1]);
            let cosines: Vec<String> = (0..3).map(|k| format!("{:.2} (value {:.1})", axes[k].dot(axis).abs(), vals[k])).collect();
            println!("  turn best -> oracle {:.1} deg; |cos| to the weighted principal axes: {}", ang.to_degrees(), cosines.join(", "));
            cands.push(cubecorr::align::RotationCandidate { rotation: rot, correlation: f64::NAN });
        }
        let bb = mt.bounding_box().unwrap();
        println!("target extent {:?}", bb.max - bb.min);
        println!("{a} -> {b}: {} candidates (prepared in {:.1} s)", cands.len(), t0.elapsed().as_secs_f64());
        if cands.len() < 2 && std::env::var("ALL").is_err() {
            continue;
        }
        let reg_opts = opts.registration_options();
        let tgt_sphere = MeshLocator::new(&tgt.sphere, &mt.faces);
        for (ci, c) in cands.iter().enumerate() {
            let rotated: Vec<Vec3> = src.sphere.iter().map(|p| (c.rotation * *p).normalize()).collect();
            let mut r = Registrar::new(&rotated, &ms.faces, &src.channels, &tgt.sphere, &mt.faces, &tgt.channels, &reg_opts).unwrap();
            let distortion = |r: &Registrar| {
                geodesic_distortion(&ds, &samples, r.src_positions(), &geo_t, r.tgt_positions(), mt.area().sqrt()).unwrap()
            };
            let mut line = format!(
                "  cand {ci}: angle {:6.1} corr {:.3}",
                cubecorr::align::axis_angle(c.rotation).1.to_degrees(),
                c.correlation
            );
            line += &format!(" | rigid curv {:.3}", rigid_signal_correlation(&src.sphere, c.rotation, &tgt_sphere, &hs, &ht));
            for _ in 0..opts.selection_levels {
                r.run_level(&Progress::none()).unwrap();
            }
            // REALIGN: the rigid part of the coarse registration folded into the rotation, then registered again
            let realigned = if std::env::var("REALIGN").is_ok() {
                let rs = cubecorr::align::least_squares_rotation(&rotated, r.src_positions());
                let rt = cubecorr::align::least_squares_rotation(&tgt.sphere, r.tgt_positions());
                let rot2 = rt.transpose() * rs * c.rotation;
                let rotated2: Vec<Vec3> = src.sphere.iter().map(|p| (rot2 * *p).normalize()).collect();
                let mut r2 = Registrar::new(&rotated2, &ms.faces, &src.channels, &tgt.sphere, &mt.faces, &tgt.channels, &reg_opts).unwrap();
                r2.run_all(&Progress::none()).unwrap();
                let reg2 = r2.finish();
                let loc2 = MeshLocator::new(&reg2.tgt_positions, &mt.faces);
                let fwd2: Vec<_> = reg2.src_positions.iter().map(|p| loc2.nearest_point(*p)).collect();
                let e2 = evaluate_forward_with(&mt, &geo_t, &fwd2, &vec![false; fwd2.len()], &gt, &Progress::none()).unwrap();
                format!(" | realigned by {:.1} deg: NGE {:.4}", cubecorr::align::axis_angle(rot2 * c.rotation.transpose()).1.to_degrees(), e2.all.mean)
            } else {
                String::new()
            };
            line += &format!(" | coarse sym {:.4} dist {:.4} curv {:.3} ext {:.4}", r.symmetric_residual(), distortion(&r), curv(&r), ext(&r));
            if std::env::var("ZOOMOUT").is_ok() {
                let (f0, f20) = (spectral_fit(&r, &bs, &bt, &mt, 0.0), spectral_fit(&r, &bs, &bt, &mt, 20.0));
                line += &format!(" zres0 {f0:.4} zres20 {f20:.4}");
            }
            if std::env::var("ZDIST").is_ok() {
                let (zd, map) = refined_distortion(&r, &bs, &bt, &ms, &mt, &ds, &samples, &geo_t);
                let e = cubecorr::eval::evaluate_vertex_map(&mt, &geo_t, &map, &gt, &Progress::none()).unwrap();
                line += &format!(" zdist {zd:.4} znge {:.4}", cubecorr::eval::summarize(&e.errors).mean);
                // agreement of per-vertex signals through the refined map: Pearson correlation of the finest
                // HKS channel and of the smoothed mean curvature (source vertex against its image)
                let descs: Vec<f64> =
                    (0..src.channels.len()).map(|c| signal_correlation(&src.channels[c], &tgt.channels[c], &map)).collect();
                line += &format!(
                    " zdesc {:.4} zdescmean {:.4} zcurv {:.4}",
                    descs[descs.len() - 1],
                    descs.iter().sum::<f64>() / descs.len() as f64,
                    signal_correlation(&hs, &ht, &map)
                );
                // the pipeline's own selection score: the same correlation through the maps refined with
                // `MatchOptions::selection_zoomout`
                let sel = refined_vertex_map(r.src_positions(), &ms, r.tgt_positions(), &mt, &bs, &bt, &opts.selection_zoomout).unwrap();
                line += &format!(" zsel {:.4}", signal_correlation(&hs, &ht, &sel));
            }
            if std::env::var("COARSE_ONLY").is_ok() {
                println!("{line}{realigned}");
                continue;
            }
            r.run_all(&Progress::none()).unwrap();
            line += &format!(" | final sym {:.4} dist {:.4} curv {:.3} ext {:.4}", r.symmetric_residual(), distortion(&r), curv(&r), ext(&r));
            let reg = r.finish();
            let loc = MeshLocator::new(&reg.tgt_positions, &mt.faces);
            let fwd: Vec<_> = reg.src_positions.iter().map(|p| loc.nearest_point(*p)).collect();
            let e = evaluate_forward_with(&mt, &geo_t, &fwd, &vec![false; fwd.len()], &gt, &Progress::none()).unwrap();
            line += &format!(" | NGE {:.4}", e.all.mean);
            // which rigid motion of the target takes ground-truth points to predicted points
            let (src_idx, tgt_idx) = gt.resolve(ms.vertex_count(), mt.vertex_count()).unwrap();
            let c = mt.area_centroid();
            let pred: Vec<Vec3> = src_idx
                .iter()
                .map(|&s| {
                    let sp = fwd[s];
                    let f = mt.faces[sp.face];
                    (0..3).map(|k| sp.bary[k] * mt.positions[f[k]]).sum::<Vec3>() - c
                })
                .collect();
            let tru: Vec<Vec3> = tgt_idx.iter().map(|&t| mt.positions[t] - c).collect();
            let rot = cubecorr::align::least_squares_rotation(&tru, &pred);
            let (axis, ang) = cubecorr::align::axis_angle(rot);
            line += &format!(" | GT->pred rigid {:.0} deg about ({:.2},{:.2},{:.2})", ang.to_degrees(), axis.x, axis.y, axis.z);
            println!("{line}{realigned}");
        }
    }
}
