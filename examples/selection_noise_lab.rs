//! Selection-noise laboratory: how much the selection score of each rotation candidate
//! (`pipeline::refined_vertex_map`'s curvature correlation, the pipeline's `RefinedCurvature`) moves when
//! the candidate is nudged, and whether an average over nudged copies picks the right candidate more often
//! than the single score does.
//!
//! `cargo run --release --example selection_noise_lab` with `PAIRS` (comma-separated `a:b` names as in
//! `candidate_lab`; default: the close calls of docs/registration.md section 30), `K` nudged copies per
//! candidate (default 4), `DEG` the nudge angle in degrees (default 1), `MODE`:
//! - `rotation` (default): the candidate's rotation composed with a seeded rotation of `DEG` about a random
//!   axis, then registered on the selection levels and scored;
//! - `refine`: the candidate registered once; its registered source sphere rotated by the nudge before the
//!   selection's refinement.
//!
//! Per pair and candidate (the alignment's and the half turns the pipeline's first gate keeps; the second
//! gate is not applied): the score as the pipeline computes it, the mean and spread of the nudged scores,
//! and the mean NGE of the refined map (ground truth as in `common::truth`). At the end: on how many pairs
//! the single score and the nudged mean keep the candidate of least NGE.

use cubecorr::align::{half_turn_candidates, AlignOptions};
use cubecorr::candidate_selection::{rigid_signal_correlation, signal_correlation};
use cubecorr::math::{Mat3, Vec3};
use cubecorr::nearest_point::MeshLocator;
use cubecorr::operators::{smoothed_mean_curvature, CURVATURE_SMOOTHING};
use cubecorr::optical_flow::Registrar;
use cubecorr::pipeline::{refined_vertex_map, MatchOptions};
use cubecorr::refine::SpectralBasis;
use cubecorr::Progress;

mod common;
use common::{load_prepared, truth};

const CLOSE_CALLS: &str = "cat1:cat6,david1:david6,david11:david6,victoria1:victoria21,victoria1:victoria25,\
victoria2:victoria21,victoria2:victoria23,victoria21:victoria4,michael11:michael16,cat-06:cat-08,lion-04:lion-06";

/// A seeded rotation of `deg` degrees about a random axis (splitmix64 of `seed`).
fn nudge(seed: u64, deg: f64) -> Mat3 {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x2545_F491_4F6C_DD1D);
    let mut next = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / u64::MAX as f64 * 2.0 - 1.0
    };
    let axis = loop {
        let v = Vec3::new(next(), next(), next());
        if v.length() > 0.1 && v.length() <= 1.0 {
            break v.normalize();
        }
    };
    Mat3::from_axis_angle(axis, deg.to_radians())
}

fn main() {
    let opts = MatchOptions::default();
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| CLOSE_CALLS.into());
    let k: u64 = std::env::var("K").ok().and_then(|v| v.parse().ok()).unwrap_or(4);
    let deg: f64 = std::env::var("DEG").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0);
    let mode = std::env::var("MODE").unwrap_or_else(|_| "rotation".into());
    let (mut single_right, mut mean_right, mut counted) = (0, 0, 0);
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let Some((_, _, src, tgt)) = load_prepared(a, b, &opts) else { continue };
        let hs = smoothed_mean_curvature(&src.mesh, CURVATURE_SMOOTHING).unwrap();
        let ht = smoothed_mean_curvature(&tgt.mesh, CURVATURE_SMOOTHING).unwrap();
        let al = AlignOptions::default();
        let cands = common::alignment_candidates(&src, &tgt, &opts);
        let turns = half_turn_candidates(&cands[0], &cands, &tgt.sphere, tgt.channels.last().unwrap(), al.min_separation_degrees);
        let locator = MeshLocator::new(&tgt.sphere, &tgt.mesh.faces);
        let best = rigid_signal_correlation(&src.sphere, cands[0].rotation, &locator, &hs, &ht);
        let kept: Vec<_> = turns
            .iter()
            .filter(|t| best - rigid_signal_correlation(&src.sphere, t.rotation, &locator, &hs, &ht) <= opts.half_turn_margin)
            .collect();
        let all: Vec<(Mat3, bool)> = cands.iter().map(|c| (c.rotation, false)).chain(kept.iter().map(|t| (t.rotation, true))).collect();
        if all.len() < 2 {
            println!("{a} -> {b}: one candidate");
            continue;
        }
        let mass = cubecorr::hks::HksOptions::default().mass;
        let bs = SpectralBasis::new(&src.eigenpairs, &src.mesh.normalized_unit_area().0, mass);
        let bt = SpectralBasis::new(&tgt.eigenpairs, &tgt.mesh.normalized_unit_area().0, mass);
        let reg_opts = opts.registration_options();
        let geo_t = cubecorr::eval::HeatGeodesics::new(&tgt.mesh, &cubecorr::eval::HeatOptions::default()).unwrap();
        let gt = truth(a, b);
        let register = |rot: Mat3| {
            let rotated: Vec<Vec3> = src.sphere.iter().map(|p| (rot * *p).normalize()).collect();
            let mut r = Registrar::new(&rotated, &src.mesh.faces, &src.channels, &tgt.sphere, &tgt.mesh.faces, &tgt.channels, &reg_opts).unwrap();
            for _ in 0..opts.selection_levels {
                r.run_level(&Progress::none()).unwrap();
            }
            (r.src_positions().to_vec(), r.tgt_positions().to_vec())
        };
        let score = |sp: &[Vec3], tp: &[Vec3]| {
            let map = refined_vertex_map(sp, &src.mesh, tp, &tgt.mesh, &bs, &bt, &opts.selection_zoomout).unwrap();
            (signal_correlation(&hs, &ht, &map), map)
        };
        let mut rows = Vec::new();
        for (ci, (rot, half)) in all.iter().enumerate() {
            let (sp, tp) = register(*rot);
            let (s0, map) = score(&sp, &tp);
            let e = cubecorr::eval::evaluate_vertex_map(&tgt.mesh, &geo_t, &map, &gt, &Progress::none()).unwrap();
            let nge = cubecorr::eval::summarize(&e.errors).mean;
            let nudged: Vec<f64> = (1..=k)
                .map(|seed| {
                    let q = nudge(seed * 1000 + ci as u64, deg);
                    if mode == "refine" {
                        let moved: Vec<Vec3> = sp.iter().map(|p| (q * *p).normalize()).collect();
                        score(&moved, &tp).0
                    } else {
                        let (sq, tq) = register(q * *rot);
                        score(&sq, &tq).0
                    }
                })
                .collect();
            let mean = nudged.iter().sum::<f64>() / k as f64;
            let sd = (nudged.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / k as f64).sqrt();
            let shown: Vec<String> = nudged.iter().map(|s| format!("{s:.4}")).collect();
            println!(
                "{a} -> {b} #{ci}{}: score {s0:.4} nudged mean {mean:.4} sd {sd:.4} [{}] nge {nge:.4}",
                if *half { " H" } else { "" },
                shown.join(" ")
            );
            rows.push((s0, (s0 + mean * k as f64) / (k + 1) as f64, nge));
        }
        let argmax = |f: &dyn Fn(&(f64, f64, f64)) -> f64| (0..rows.len()).max_by(|&x, &y| f(&rows[x]).total_cmp(&f(&rows[y])).then(y.cmp(&x))).unwrap();
        let right = (0..rows.len()).min_by(|&x, &y| rows[x].2.total_cmp(&rows[y].2)).unwrap();
        let (single, mean) = (argmax(&|r| r.0), argmax(&|r| r.1));
        println!("{a} -> {b}: least NGE #{right}, single score keeps #{single}, mean of {} keeps #{mean}", k + 1);
        counted += 1;
        single_right += usize::from(single == right);
        mean_right += usize::from(mean == right);
    }
    println!("{counted} pairs: single score right on {single_right}, mean right on {mean_right} (MODE {mode}, K {k}, DEG {deg})");
}
