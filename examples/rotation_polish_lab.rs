//! Rotation polishing laboratory: does a local search over rotations, scored by the symmetric residual
//! after the coarse selection levels, find a better start for the registration than the kept rotation?
//!
//! `cargo run --release --example rotation_polish_lab` with `PAIRS` (as candidate_lab: `cat-05:cat-07`
//! Sumner, `david0:david1` TOSCA-5k), `STEPS` (comma-separated turn angles in degrees, one round each,
//! default `20,10,5`), `LEVELS` (coarse levels registered per trial, default the selection levels, 2). For each pair: the pipeline's result (default options), then from the pipeline's kept
//! rotation (the chosen candidate after `realign`) rounds of six turns by the round's angle about the
//! target frame's axes (+-x, +-y, +-z); each turn is registered through the coarse selection levels and the
//! one with the smallest symmetric residual, when below the current one, becomes the current rotation. The
//! polished rotation is registered through every level, its maps refined as the pipeline refines them, and
//! evaluated. Prints the mean / p95 / p99 NGE of both, their angles to the ground-truth rotation
//! (least-squares rotation of the source sphere's ground-truth points onto the target sphere's) and the
//! time of the search.

use std::time::Instant;

use cubecorr::align::{axis_angle, least_squares_rotation, rotation_angle_between};
use cubecorr::eval::{evaluate_vertex_map, summarize, HeatGeodesics, HeatOptions};
use cubecorr::math::{Mat3, Vec3};
use cubecorr::nearest_point::MeshLocator;
use cubecorr::optical_flow::Registrar;
use cubecorr::pipeline::{match_prepared, MatchOptions};
use cubecorr::refine::{zoomout_pair, Anchors, SpectralBasis};
use cubecorr::Progress;

mod common;
use common::{load_prepared, truth};

fn main() {
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "cat-05:cat-07".into());
    let steps: Vec<f64> = std::env::var("STEPS").unwrap_or_else(|_| "20,10,5".into()).split(',').map(|s| s.parse().expect("degrees")).collect();
    let opts = MatchOptions::default();
    let reg_opts = opts.registration_options();
    let levels: usize = std::env::var("LEVELS").ok().and_then(|s| s.parse().ok()).unwrap_or(opts.selection_levels);
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let Some((ms, mt, src, tgt)) = load_prepared(a, b, &opts) else { continue };
        let gt = truth(a, b);
        let geo = HeatGeodesics::new(&mt, &HeatOptions::default()).unwrap();
        let nge = |map: &[usize]| summarize(&evaluate_vertex_map(&mt, &geo, map, &gt, &Progress::none()).unwrap().errors);
        let result = match_prepared(&src, &tgt, &opts, &Progress::none()).unwrap();
        let kept = Mat3::from_cols_array_2d(&result.report.rotation).transpose();
        let (si, ti) = gt.resolve(ms.vertex_count(), mt.vertex_count()).unwrap();
        let oracle = least_squares_rotation(&si.iter().map(|&i| src.sphere[i]).collect::<Vec<_>>(), &ti.iter().map(|&i| tgt.sphere[i]).collect::<Vec<_>>());
        let base = nge(&result.forward_vertices);

        let rotate = |r: Mat3| -> Vec<Vec3> { src.sphere.iter().map(|p| (r * *p).normalize()).collect() };
        let coarse_residual = |r: Mat3| -> f64 {
            let mut reg = Registrar::new(&rotate(r), &ms.faces, &src.channels, &tgt.sphere, &mt.faces, &tgt.channels, &reg_opts).unwrap();
            for _ in 0..levels {
                reg.run_level(&Progress::none()).unwrap();
            }
            reg.symmetric_residual()
        };
        let t0 = Instant::now();
        let mut current = kept;
        let mut current_residual = coarse_residual(kept);
        let start_residual = current_residual;
        let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        for &deg in &steps {
            let trials: Vec<(f64, Mat3)> = axes
                .iter()
                .map(|&ax| {
                    let r = Mat3::from_axis_angle(ax, deg.to_radians()) * current;
                    (coarse_residual(r), r)
                })
                .collect();
            let (res, r) = trials.into_iter().min_by(|x, y| x.0.total_cmp(&y.0)).unwrap();
            if res < current_residual {
                (current, current_residual) = (r, res);
            }
        }
        let search_s = t0.elapsed().as_secs_f64();
        let mut reg = Registrar::new(&rotate(current), &ms.faces, &src.channels, &tgt.sphere, &mt.faces, &tgt.channels, &reg_opts).unwrap();
        reg.run_all(&Progress::none()).unwrap();
        let done = reg.finish();
        let locate = |on: &[Vec3], faces| MeshLocator::try_new(on, faces).unwrap();
        let (lt, ls) = (locate(&done.tgt_positions, &mt.faces), locate(&done.src_positions, &ms.faces));
        let forward: Vec<usize> = done.src_positions.iter().map(|p| lt.nearest_vertex(*p)).collect();
        let backward: Vec<usize> = done.tgt_positions.iter().map(|p| ls.nearest_vertex(*p)).collect();
        let mass = cubecorr::hks::HksOptions::default().mass;
        let bs = SpectralBasis::new(&src.eigenpairs, &ms.normalized_unit_area().0, mass);
        let bt = SpectralBasis::new(&tgt.eigenpairs, &mt.normalized_unit_area().0, mass);
        let anchors = Anchors { source: &done.src_positions, target: &done.tgt_positions };
        let (refined, _) = zoomout_pair(&bs, &bt, &forward, &backward, Some(anchors), &opts.zoomout, &Progress::none(), "z").unwrap();
        let polished = nge(&refined.vertices);
        println!(
            "{a} -> {b}: pipeline mean {:.4} p95 {:.4} p99 {:.4} (kept rotation {:.1} deg from the truth, coarse residual {start_residual:.4}) | polished mean {:.4} p95 {:.4} p99 {:.4} ({:.1} deg from the truth, turned {:.1} deg, residual {current_residual:.4}, search {search_s:.1} s)",
            base.mean,
            base.p95,
            base.p99,
            rotation_angle_between(kept, oracle).to_degrees(),
            polished.mean,
            polished.p95,
            polished.p99,
            rotation_angle_between(current, oracle).to_degrees(),
            axis_angle(current * kept.transpose()).1.to_degrees()
        );
    }
}
