//! Rotation polishing laboratory: the pipeline with and without the rotation polish
//! ([`cubecorr::pipeline::MatchOptions::polish_gate`]), against the ground-truth rotation.
//!
//! `cargo run --release --example rotation_polish_lab` with `PAIRS` (as candidate_lab: `cat-05:cat-07`
//! Sumner, `david0:david1` TOSCA-5k), `STEPS` (comma-separated turn angles in degrees, `polish_turns`,
//! default `20,10,5`) and `GATE` (`polish_gate`, default 0: every pair is polished; the pipeline's default
//! is 0.5). For each pair: the pipeline's result without the polish (`polish_gate` `None`, the other
//! options at their defaults) and with it, the mean / p95 / p99 NGE of both, the
//! angle of each kept rotation to the ground-truth rotation (the least-squares rotation of the source
//! sphere's ground-truth points onto the target sphere's), the coarse residuals before and after the
//! polish, the finest-level residuals of the check, the turn and the time.
//!
//! (docs/registration.md section 17 also quotes an earlier version of this laboratory that scored the turns
//! on the first coarse level only, `LEVELS=1`, with turns of 30 / 15 / 8 deg.)

use std::time::Instant;

use cubecorr::align::{least_squares_rotation, rotation_angle_between};
use cubecorr::eval::{evaluate_vertex_map, summarize, HeatGeodesics, HeatOptions};
use cubecorr::math::Mat3;
use cubecorr::pipeline::{match_prepared, MatchOptions};
use cubecorr::Progress;

mod common;
use common::{load_prepared, truth};

fn main() {
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "cat-05:cat-07".into());
    let turns: Vec<f64> = std::env::var("STEPS").unwrap_or_else(|_| "20,10,5".into()).split(',').map(|s| s.parse().expect("degrees")).collect();
    let gate: f64 = std::env::var("GATE").ok().and_then(|s| s.parse().ok()).unwrap_or(0.0);
    let plain = MatchOptions { polish_gate: None, ..MatchOptions::default() };
    let polished = MatchOptions { polish_gate: Some(gate), polish_turns: turns, ..MatchOptions::default() };
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let Some((ms, mt, src, tgt)) = load_prepared(a, b, &plain) else { continue };
        let gt = truth(a, b);
        let geo = HeatGeodesics::new(&mt, &HeatOptions::default()).unwrap();
        let nge = |map: &[usize]| summarize(&evaluate_vertex_map(&mt, &geo, map, &gt, &Progress::none()).unwrap().errors);
        let (si, ti) = gt.resolve(ms.vertex_count(), mt.vertex_count()).unwrap();
        let oracle = least_squares_rotation(&si.iter().map(|&i| src.sphere[i]).collect::<Vec<_>>(), &ti.iter().map(|&i| tgt.sphere[i]).collect::<Vec<_>>());
        let mut line = format!("{a} -> {b}:");
        for (name, opts) in [("pipeline", &plain), ("polished", &polished)] {
            let t0 = Instant::now();
            let r = match_prepared(&src, &tgt, opts, &Progress::none()).unwrap();
            let s = nge(&r.forward_vertices);
            let kept = Mat3::from_cols_array_2d(&r.report.rotation).transpose();
            line += &format!(
                " {name} mean {:.4} p95 {:.4} p99 {:.4} fine residual {:.4} ({:.1} deg from the truth, {:.1} s)",
                s.mean,
                s.p95,
                s.p99,
                r.report.candidates[r.report.chosen].residual,
                rotation_angle_between(kept, oracle).to_degrees(),
                t0.elapsed().as_secs_f64()
            );
            if let Some(p) = &r.report.polish {
                line += &format!(" [residual {:.4} -> {:.4}, turned {:.1} deg, {} coarse registrations", p.residual_before, p.residual_after, p.degrees, p.trials);
                if let Some((kept, turned)) = p.fine_residuals {
                    line += &format!(", finest level {kept:.4} kept / {turned:.4} polished");
                }
                line += "]";
            }
            line += " |";
        }
        println!("{}", line.trim_end_matches(" |"));
    }
}
