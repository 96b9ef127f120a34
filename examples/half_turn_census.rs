//! Half-turn census: for every pair of a set, the pipeline's half-turn gate before any registration, to
//! choose `MatchOptions::half_turn_margin` and to see how many half turns each margin sends to registration.
//!
//! `cargo run --release --example half_turn_census` with `SET` = `tosca` (the TOSCA-5k test pairs),
//! `sumner` (every ordered pair of poses 01-09 of the cat and of the lion) or `all` (default), or `PAIRS`
//! (comma-separated `a:b` names as in `candidate_lab`). `MATCH` (JSON `MatchOptions`, default `{}`).
//!
//! Per pair: the number of alignment candidates, the rigid curvature correlation
//! (`candidate_selection::rigid_signal_correlation` of the smoothed mean curvature) of the best candidate,
//! and of each half turn (`align::half_turn_candidates`) its drop below the best. At the end, per margin,
//! the pairs with at least one half turn kept and the half turns kept in all.
//!
//! `COARSE=1`: also, on every pair where a half turn passes the gate (`MatchOptions::half_turn_margin`),
//! every candidate (the alignment's and the kept half turns) registered on the selection levels as the
//! pipeline does, with the curvature correlation through the coarse maps' nearest vertices (`coarse`, its
//! drop below the largest) and through the refined maps (`refined`, `pipeline::refined_vertex_map`, the pipeline's selection score; the
//! largest is the candidate the pipeline keeps). At the end, per margin of a second gate after the coarse
//! levels: the half turns it would leave out, and the pairs whose kept candidate it would leave out.
//!
//! `FULL=m` (with `COARSE`; then every pair with several alignment candidates is registered too): the
//! close calls, every candidate whose refined score is within `m` of the largest, when there are two or
//! more: its drop below the largest coarse score, its refined score (`sel`), the same correlation through its
//! coarse maps refined as the pipeline refines the returned maps (`MatchOptions::zoomout`, `full`), and the
//! mean NGE of both refined maps against the ground truth (`nge_sel`, `nge_full`); `H` marks half turns.
//! `QUARTER=1`: the quarter turns (`align::quarter_turn_candidates`) are offered after the half turns, gated
//! alike (their drops follow the half turns' on each pair's line), and marked `quarter turn` / `Q`.

use std::collections::HashMap;

use cubecorr::align::{half_turn_candidates, quarter_turn_candidates, AlignOptions};
use cubecorr::candidate_selection::{rigid_signal_correlation, signal_correlation};
use cubecorr::nearest_point::MeshLocator;
use cubecorr::operators::{smoothed_mean_curvature, CURVATURE_SMOOTHING};
use cubecorr::optical_flow::Registrar;
use cubecorr::pipeline::{prepare, refined_vertex_map, MatchOptions, PreparedShape};
use cubecorr::refine::SpectralBasis;
use cubecorr::Progress;

mod common;
use common::{data, load};

/// The pairs of `SET` (or `PAIRS`).
fn pairs() -> Vec<(String, String)> {
    if let Ok(p) = std::env::var("PAIRS") {
        return p.split(',').map(|s| s.split_once(':').expect("a:b")).map(|(a, b)| (a.to_string(), b.to_string())).collect();
    }
    let set = std::env::var("SET").unwrap_or_else(|_| "all".into());
    let mut out = Vec::new();
    if set == "tosca" || set == "all" {
        let list = std::fs::read_to_string(data("tosca5k/test_pairs.txt")).expect("test_pairs.txt");
        for line in list.lines() {
            let w: Vec<&str> = line.split_whitespace().collect();
            if w.len() == 2 {
                out.push((w[0].to_string(), w[1].to_string()));
            }
        }
    }
    if set == "sumner" || set == "all" {
        for animal in ["cat", "lion"] {
            for a in 1..=9 {
                for b in 1..=9 {
                    if a != b {
                        out.push((format!("{animal}-{a:02}"), format!("{animal}-{b:02}")));
                    }
                }
            }
        }
    }
    out
}

fn main() {
    let opts = MatchOptions::from_json(&std::env::var("MATCH").unwrap_or_else(|_| "{}".into())).unwrap();
    let mut shapes: HashMap<String, Option<(PreparedShape, Vec<f64>)>> = HashMap::new();
    let margins = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 2.0];
    let (mut pairs_kept, mut turns_kept) = (vec![0usize; margins.len()], vec![0usize; margins.len()]);
    let mut counted = 0usize;
    let coarse_margins = [0.1, 0.15, 0.2, 0.25, 0.3];
    let (mut coarse_left, mut coarse_changed) = (vec![0usize; coarse_margins.len()], vec![0usize; coarse_margins.len()]);
    let mut coarse_pairs = 0usize;
    for (a, b) in pairs() {
        for name in [&a, &b] {
            shapes.entry(name.clone()).or_insert_with(|| {
                let mesh = load(name);
                match prepare(&mesh, &opts, &Progress::none()) {
                    Ok(p) => {
                        let h = smoothed_mean_curvature(&p.mesh, CURVATURE_SMOOTHING).unwrap();
                        Some((p, h))
                    }
                    Err(e) => {
                        println!("{name}: skipped ({e})");
                        None
                    }
                }
            });
        }
        let (Some((src, hs)), Some((tgt, ht))) = (&shapes[&a], &shapes[&b]) else { continue };
        let al = AlignOptions::default();
        let cands = common::alignment_candidates(src, tgt, &opts);
        let mut turns = half_turn_candidates(&cands[0], &cands, &tgt.sphere, tgt.channels.last().unwrap(), al.min_separation_degrees);
        let half_count = turns.len();
        if std::env::var("QUARTER").is_ok() {
            let offered: Vec<_> = cands.iter().chain(&turns).copied().collect();
            turns.extend(quarter_turn_candidates(&cands[0], &offered, &tgt.sphere, tgt.channels.last().unwrap(), al.min_separation_degrees));
        }
        let locator = MeshLocator::new(&tgt.sphere, &tgt.mesh.faces);
        let best = rigid_signal_correlation(&src.sphere, cands[0].rotation, &locator, hs, ht);
        let drops: Vec<f64> = turns.iter().map(|t| best - rigid_signal_correlation(&src.sphere, t.rotation, &locator, hs, ht)).collect();
        let shown: Vec<String> = drops.iter().map(|d| format!("{d:.3}")).collect();
        println!("{a} -> {b}: {} candidates, best rigid curv {best:.3}, half-turn drops [{}]", cands.len(), shown.join(", "));
        counted += 1;
        let kept: Vec<_> = turns.iter().zip(&drops).enumerate().filter(|(_, (_, d))| **d <= opts.half_turn_margin).map(|(k, (t, _))| (*t, k >= half_count)).collect();
        let full_margin: Option<f64> = std::env::var("FULL").ok().and_then(|v| v.parse().ok());
        if std::env::var("COARSE").is_ok() && (!kept.is_empty() || (full_margin.is_some() && cands.len() > 1)) {
            coarse_pairs += usize::from(!kept.is_empty());
            let mass = cubecorr::hks::HksOptions::default().mass;
            let bs = SpectralBasis::new(&src.eigenpairs, &src.mesh.normalized_unit_area().0, mass);
            let bt = SpectralBasis::new(&tgt.eigenpairs, &tgt.mesh.normalized_unit_area().0, mass);
            let reg_opts = opts.registration_options();
            let all: Vec<_> = cands.iter().map(|c| (c, false)).chain(kept.iter().map(|(c, _)| (c, true))).collect();
            let quarter: Vec<bool> = cands.iter().map(|_| false).chain(kept.iter().map(|k| k.1)).collect();
            let mut scores = Vec::new();
            let mut spheres = Vec::new();
            for (c, _) in &all {
                let rotated: Vec<_> = src.sphere.iter().map(|p| (c.rotation * *p).normalize()).collect();
                let mut r = Registrar::new(&rotated, &src.mesh.faces, &src.channels, &tgt.sphere, &tgt.mesh.faces, &tgt.channels, &reg_opts).unwrap();
                for _ in 0..opts.selection_levels {
                    r.run_level(&Progress::none()).unwrap();
                }
                let (sp, tp) = (r.src_positions(), r.tgt_positions());
                let on_t = MeshLocator::new(tp, &tgt.mesh.faces);
                let fwd: Vec<usize> = sp.iter().map(|p| on_t.nearest_vertex(*p)).collect();
                let refined = refined_vertex_map(sp, &src.mesh, tp, &tgt.mesh, &bs, &bt, &opts.selection_zoomout).unwrap();
                scores.push((signal_correlation(hs, ht, &fwd), signal_correlation(hs, ht, &refined)));
                spheres.push((sp.to_vec(), tp.to_vec()));
            }
            if let Some(fm) = full_margin {
                let top1 = scores.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
                let top0 = scores.iter().map(|s| s.0).fold(f64::NEG_INFINITY, f64::max);
                let close: Vec<usize> = (0..all.len()).filter(|&i| scores[i].1 >= top1 - fm).collect();
                if close.len() >= 2 {
                    let geo_t = cubecorr::eval::HeatGeodesics::new(&tgt.mesh, &cubecorr::eval::HeatOptions::default()).unwrap();
                    let gt = common::truth(&a, &b);
                    let shown: Vec<String> = close
                        .iter()
                        .map(|&i| {
                            let (sp, tp) = &spheres[i];
                            let full = refined_vertex_map(sp, &src.mesh, tp, &tgt.mesh, &bs, &bt, &opts.zoomout).unwrap();
                            let sel = refined_vertex_map(sp, &src.mesh, tp, &tgt.mesh, &bs, &bt, &opts.selection_zoomout).unwrap();
                            let nge = |m: &[usize]| {
                                let e = cubecorr::eval::evaluate_vertex_map(&tgt.mesh, &geo_t, m, &gt, &Progress::none()).unwrap();
                                cubecorr::eval::summarize(&e.errors).mean
                            };
                            format!("{}#{i} coarse {:.3} sel {:.4} full {:.4} nge_sel {:.4} nge_full {:.4}", if quarter[i] { "Q" } else if all[i].1 { "H" } else { "" }, top0 - scores[i].0, scores[i].1, signal_correlation(hs, ht, &full), nge(&sel), nge(&full))
                        })
                        .collect();
                    println!("    close: {}", shown.join("; "));
                }
            }
            let top = scores.iter().map(|s| s.0).fold(f64::NEG_INFINITY, f64::max);
            let pick = (0..scores.len()).max_by(|&x, &y| scores[x].1.total_cmp(&scores[y].1).then(y.cmp(&x))).unwrap();
            let shown: Vec<String> = all
                .iter()
                .zip(&scores)
                .enumerate()
                .map(|(i, ((_, ht), s))| format!("{}{}coarse drop {:.3} refined {:.3}", if quarter[i] { "quarter turn " } else if *ht { "half turn " } else { "" }, if i == pick { "KEPT " } else { "" }, top - s.0, s.1))
                .collect();
            println!("    coarse: {}", shown.join("; "));
            for (m, margin) in coarse_margins.iter().enumerate() {
                let left = |i: usize| all[i].1 && !(scores[i].0 >= top - margin);
                coarse_left[m] += (0..all.len()).filter(|&i| left(i)).count();
                coarse_changed[m] += usize::from(left(pick));
            }
        }
        for (m, margin) in margins.iter().enumerate() {
            let kept = drops.iter().filter(|d| **d <= *margin).count();
            turns_kept[m] += kept;
            pairs_kept[m] += usize::from(kept > 0);
        }
    }
    println!("{counted} pairs");
    for (m, margin) in margins.iter().enumerate() {
        println!("margin {margin}: {} pairs with a half turn kept, {} half turns kept", pairs_kept[m], turns_kept[m]);
    }
    if coarse_pairs > 0 {
        println!("second gate over {coarse_pairs} pairs with a kept half turn:");
        for (m, margin) in coarse_margins.iter().enumerate() {
            println!("coarse margin {margin}: {} half turns left out, {} pairs whose kept candidate is left out", coarse_left[m], coarse_changed[m]);
        }
    }
}
