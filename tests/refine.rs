//! The spectral refinement (`cubecorr::refine`, ZoomOut) on generated shapes: it repairs a perturbed
//! identity map between two copies of a shape, a pair of maps refined together corrects one by the other,
//! and it improves a registered pose pair. Run: `cargo test --release --test refine -- --nocapture` (prints the
//! figures).

use cubecorr::eval::GroundTruth;
use cubecorr::evaluate::evaluate_forward;
use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::mesh::generate::{creature, sample, CreatureParams};
use cubecorr::pipeline::{run, MatchOptions, Refinement};
use cubecorr::operators::{smoothed_mean_curvature, CURVATURE_SMOOTHING};
use cubecorr::refine::{vertex_points, zoomout, zoomout_pair, Descriptors, SpectralBasis, ZoomOutOptions};
use cubecorr::{Progress, TriMesh};

fn basis(mesh: &TriMesh, k: usize) -> SpectralBasis {
    let opts = HksOptions { k, ..HksOptions::default() };
    let solver = HksSolver::new(mesh, &opts, &Progress::none()).expect("eigenpairs");
    SpectralBasis::new(solver.eigenpairs(), &mesh.normalized_unit_area().0, opts.mass)
}

/// Seeded xorshift64.
fn next(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

fn neighbours(mesh: &TriMesh) -> Vec<Vec<usize>> {
    let mut adj = vec![Vec::new(); mesh.vertex_count()];
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if !adj[a].contains(&b) {
                adj[a].push(b);
                adj[b].push(a);
            }
        }
    }
    adj
}

fn mean_distance(mesh: &TriMesh, map: &[usize]) -> f64 {
    let s = mesh.area().sqrt();
    map.iter().enumerate().map(|(i, &j)| (mesh.positions[i] - mesh.positions[j]).length()).sum::<f64>() / map.len() as f64 / s
}

/// The identity map of `mesh` with every vertex moved by a random walk of `steps` steps along edges
/// (seeded).
fn perturbed_identity(mesh: &TriMesh, steps: usize, seed: u64) -> Vec<usize> {
    let adj = neighbours(mesh);
    let mut state = seed;
    (0..mesh.vertex_count())
        .map(|mut v| {
            for _ in 0..steps {
                v = adj[v][(next(&mut state) % adj[v].len() as u64) as usize];
            }
            v
        })
        .collect()
}

fn exact_fraction(map: &[usize]) -> f64 {
    map.iter().enumerate().filter(|(i, j)| i == *j).count() as f64 / map.len() as f64
}

#[test]
fn zoomout_repairs_a_perturbed_identity_map() {
    let mesh = creature(&CreatureParams::default(), 40);
    let b = basis(&mesh, 60);
    let perturbed = perturbed_identity(&mesh, 3, 0x2545f4914f6cdd1d);
    let opts = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 0.0, ..ZoomOutOptions::default() };
    let refined = zoomout(&b, &b, &perturbed, None, &opts, &Progress::none(), "test").expect("zoomout");
    let (exact_before, exact) = (exact_fraction(&perturbed), exact_fraction(&refined.vertices));
    let (before, after) = (mean_distance(&mesh, &perturbed), mean_distance(&mesh, &refined.vertices));
    println!(
        "{} vertices: identity on {:.1}% -> {:.1}% of them, mean distance {before:.4} -> {after:.5} sqrt(area)",
        mesh.vertex_count(),
        100.0 * exact_before,
        100.0 * exact
    );
    // measured: identity on 4.6% -> 87.7% of the vertices, mean distance 0.048 -> 0.0049 (the descent from 60
    // on; 86.4% and 0.0059 with it from 40)
    assert!(exact > 0.8, "identity recovered on {exact}");
    assert!(after < 0.2 * before, "mean distance {before} -> {after}");
    // the surface points are the chosen vertices themselves
    let points = vertex_points(&refined.vertices, &mesh);
    for (p, &v) in points.iter().zip(&refined.vertices) {
        let corner = mesh.faces[p.face].iter().position(|&u| u == v).expect("a corner of the face");
        assert_eq!(p.bary[corner], 1.0);
    }
}

#[test]
fn zoomout_pair_shares_one_functional_map() {
    // a badly perturbed forward map (6-step walks) with an exact backward map: refined together, the
    // backward map's functional map (the identity) corrects the forward one; refined independently, the
    // pair gives exactly what two single-map calls give
    let mesh = creature(&CreatureParams::default(), 40);
    let b = basis(&mesh, 60);
    let forward = perturbed_identity(&mesh, 6, 0x9e3779b97f4a7c15);
    let backward: Vec<usize> = (0..mesh.vertex_count()).collect();
    let together = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 0.0, bidirectional: true, descent_from: usize::MAX, ..ZoomOutOptions::default() };
    let apart = ZoomOutOptions { bidirectional: false, ..together.clone() };
    let p = Progress::none();
    let (f_together, b_together) = zoomout_pair(&b, &b, &forward, &backward, None, None, &together, &p, "t").expect("pair");
    let (f_apart, b_apart) = zoomout_pair(&b, &b, &forward, &backward, None, None, &apart, &p, "t").expect("pair");
    let single = zoomout(&b, &b, &forward, None, &apart, &p, "t").expect("single");
    let single_back = zoomout(&b, &b, &backward, None, &apart, &p, "t").expect("single");
    assert_eq!(f_apart.vertices, single.vertices);
    assert_eq!(b_apart.vertices, single_back.vertices);
    let (e0, e_apart, e_together) = (exact_fraction(&forward), exact_fraction(&f_apart.vertices), exact_fraction(&f_together.vertices));
    println!(
        "forward identity on {:.1}% -> {:.1}% apart, {:.1}% together (backward {:.1}% together)",
        100.0 * e0,
        100.0 * e_apart,
        100.0 * e_together,
        100.0 * exact_fraction(&b_together.vertices)
    );
    assert!(e_together > e_apart + 0.02, "together {e_together} vs apart {e_apart}");
    assert!(e_together > 0.9, "together {e_together}");
}

#[test]
fn the_descent_search_finds_what_the_exact_search_finds() {
    // the same refinement with every search exact and with the searches from k = 30 on a descent on the
    // mesh (from the previous round's vertex): nearly the same map, as accurate
    let mesh = creature(&CreatureParams::default(), 40);
    let b = basis(&mesh, 60);
    let perturbed = perturbed_identity(&mesh, 3, 0x2545f4914f6cdd1d);
    let backward: Vec<usize> = (0..mesh.vertex_count()).collect();
    let exact = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 0.0, descent_from: usize::MAX, ..ZoomOutOptions::default() };
    let descent = ZoomOutOptions { descent_from: 30, ..exact.clone() };
    let p = Progress::none();
    let (e, _) = zoomout_pair(&b, &b, &perturbed, &backward, None, None, &exact, &p, "t").expect("exact");
    let (d, _) = zoomout_pair(&b, &b, &perturbed, &backward, None, None, &descent, &p, "t").expect("descent");
    let same = e.vertices.iter().zip(&d.vertices).filter(|(a, b)| a == b).count() as f64 / e.vertices.len() as f64;
    let (exact_e, exact_d) = (exact_fraction(&e.vertices), exact_fraction(&d.vertices));
    let (dist_e, dist_d) = (mean_distance(&mesh, &e.vertices), mean_distance(&mesh, &d.vertices));
    println!("descent from 30: the same vertex as the exact search for {:.1}%, identity {:.1}% / {:.1}% (exact / descent), mean distance {dist_e:.5} / {dist_d:.5}", 100.0 * same, 100.0 * exact_e, 100.0 * exact_d);
    assert!(same > 0.95, "the same vertex for {same}");
    assert!(exact_d > exact_e - 0.02, "identity on {exact_d} vs {exact_e}");
    // measured: the same vertex for 98.6%, identity 98.7% / 97.3%, mean distance 0.00026 / 0.00082 sqrt(area);
    // the bound: a tenth of the mean edge length more
    let edge = mesh.mean_edge_length() / mesh.area().sqrt();
    assert!(dist_d < dist_e + 0.1 * edge, "mean distance {dist_d} vs {dist_e} (edge {edge})");
    // the descent's answer is a local minimum of the search's distance among the edge neighbours
    let k = 60;
    let dist = |i: usize, j: usize| -> f64 { (0..k).map(|c| (d.embedding[i * k + c] - b.rows[j * b.k + c]).powi(2)).sum() };
    for (i, &j) in d.vertices.iter().enumerate() {
        for &n in &b.neighbours[j] {
            assert!(dist(i, j) <= dist(i, n), "vertex {i}: neighbour {n} of {j} is nearer");
        }
    }
}

/// Two copies of the creature (resolution 40; the truth is the identity) with the source anchors misplaced
/// as by a registration off by a rigid turn of 0.25 rad, and the maps those anchors give (nearest vertices).
struct TurnedAnchors {
    mesh: TriMesh,
    basis: SpectralBasis,
    /// The unit-area copy whose positions are the target anchors.
    unit: TriMesh,
    /// Source anchors: `unit`'s positions turned.
    turned: Vec<cubecorr::math::Vec3>,
    forward: Vec<usize>,
    backward: Vec<usize>,
}

fn turned_anchors() -> TurnedAnchors {
    let mesh = creature(&CreatureParams::default(), 40);
    let basis = basis(&mesh, 60);
    let unit = mesh.normalized_unit_area().0;
    let turn = cubecorr::math::Mat3::from_axis_angle(cubecorr::math::Vec3::new(0.3, 1.0, 0.2).normalize(), 0.25);
    let turned: Vec<_> = unit.positions.iter().map(|&p| turn * p).collect();
    let nearest = |from: &[cubecorr::math::Vec3], among: &[cubecorr::math::Vec3]| -> Vec<usize> {
        from.iter()
            .map(|&p| (0..among.len()).min_by(|&a, &c| (among[a] - p).length_squared().total_cmp(&(among[c] - p).length_squared())).unwrap())
            .collect()
    };
    let (forward, backward) = (nearest(&turned, &unit.positions), nearest(&unit.positions, &turned));
    TurnedAnchors { mesh, basis, unit, turned, forward, backward }
}

#[test]
fn reanchored_passes_walk_away_from_misplaced_anchors() {
    // two copies of a shape (the truth is the identity) with anchors misplaced as by a registration that is
    // off by a rigid turn of 0.25 rad: the first pass stays near the anchors' map, each re-anchored pass
    // starts from where the previous one ended and gets nearer the identity, for both maps
    let TurnedAnchors { mesh, basis: b, unit, turned, forward, backward } = turned_anchors();
    let anchors = cubecorr::refine::Anchors { source: &turned, target: &unit.positions };
    // the passes alone, without the extrapolation of the moved anchors (its own test below)
    let once = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 20.0, reanchor_weight: 20.0, reanchor_last_weight: 20.0, reanchor_passes: 0, reanchor_extrapolation: 0.0, ..ZoomOutOptions::default() };
    let p = Progress::none();
    let run = |passes: usize| zoomout_pair(&b, &b, &forward, &backward, Some(anchors), None, &ZoomOutOptions { reanchor_passes: passes, ..once.clone() }, &p, "t").expect("pair");
    let errors: Vec<(f64, f64)> = [0, 2, 4].iter().map(|&n| { let (f, bw) = run(n); (mean_distance(&mesh, &f.vertices), mean_distance(&mesh, &bw.vertices)) }).collect();
    println!("mean distance to the identity, forward / backward: start {:.4} / {:.4}, passes 0, 2, 4: {errors:.4?} sqrt(area)", mean_distance(&mesh, &forward), mean_distance(&mesh, &backward));
    // measured: 0.0077 / 0.0078 after one pass, 0.0016 / 0.0015 after two more and after four more
    assert!(errors[1].0 < 0.5 * errors[0].0 && errors[1].1 < 0.5 * errors[0].1, "two passes: {errors:?}");
    assert!(errors[2].0 < 1.05 * errors[1].0 && errors[2].1 < 1.05 * errors[1].1, "four passes: {errors:?}");
    // without anchors there is nothing to re-anchor: the passes are not run
    let plain = ZoomOutOptions { anchor_weight: 0.0, ..once.clone() };
    let (a, _) = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), None, &plain, &p, "t").expect("plain");
    let (c, _) = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), None, &ZoomOutOptions { reanchor_passes: 4, ..plain }, &p, "t").expect("plain");
    assert_eq!(a.vertices, c.vertices);
    // the progress of all passes together rises to 1
    let seen = std::cell::RefCell::new(Vec::new());
    let callback = |_: &str, f: f64| {
        seen.borrow_mut().push(f);
        true
    };
    zoomout_pair(&b, &b, &forward, &backward, Some(anchors), None, &ZoomOutOptions { reanchor_passes: 2, ..once.clone() }, &Progress::new(&callback), "t").expect("pair");
    let seen = seen.into_inner();
    assert!(seen.windows(2).all(|w| w[0] <= w[1]) && seen.last() == Some(&1.0), "{seen:?}");
    // the start, the six rounds of the first pass (10 ... 60 by 10), four of each later one (10, 30, 50, 60)
    assert_eq!(seen.len(), 1 + 6 + 2 * 4, "{seen:?}");
}

#[test]
fn extrapolated_anchors_walk_further_in_as_many_passes() {
    // the set-up of `reanchored_passes_walk_away_from_misplaced_anchors` (anchors off by a rigid turn of
    // 0.25 rad, the truth the identity) with anchors so firm that each pass moves the maps only part of the
    // way: extrapolating the moved anchors (`reanchor_extrapolation`) gets nearer the identity in the same
    // number of passes than anchoring each pass where the previous one ended
    let TurnedAnchors { mesh, basis: b, unit, turned, forward, backward } = turned_anchors();
    let anchors = cubecorr::refine::Anchors { source: &turned, target: &unit.positions };
    // by the forward residual alone: the symmetric search (the default) goes further in each pass here, so
    // a full extrapolated step overshoots (measured at weight 42.4, the same anchors relative to the spectral
    // term: 0.0019 without the extrapolation, 0.0041 with it; at weight 30, 0.0018 and 0.0012)
    let firm = ZoomOutOptions {
        k_start: 10,
        k_end: 60,
        step: 10,
        anchor_weight: 60.0,
        reanchor_weight: 60.0,
        reanchor_last_weight: 60.0,
        reanchor_passes: 5,
        symmetric_search: false,
        ..ZoomOutOptions::default()
    };
    let p = Progress::none();
    let error = |beta: f64| {
        let (f, bw) = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), None, &ZoomOutOptions { reanchor_extrapolation: beta, ..firm.clone() }, &p, "t").expect("pair");
        (mean_distance(&mesh, &f.vertices), mean_distance(&mesh, &bw.vertices))
    };
    let (plain, extrapolated) = (error(0.0), error(1.0));
    println!("mean distance to the identity after 5 passes, forward / backward: start {:.4} / {:.4}, beta 0 {plain:.4?}, beta 1 {extrapolated:.4?} sqrt(area)", mean_distance(&mesh, &forward), mean_distance(&mesh, &backward));
    // measured: forward 0.0056 without, 0.0026 with (weight 20 instead of 60: 0.0016 and 0.0011; with 2 or 3
    // passes at weight 60 a full step overshoots, 0.0150 against 0.0167 after 3, so the test takes 5)
    assert!(extrapolated.0 < 0.7 * plain.0 && extrapolated.1 < 0.7 * plain.1, "beta 0 {plain:?}, beta 1 {extrapolated:?}");
    // values outside 0 ..= MAX_REANCHOR_EXTRAPOLATION are refused, naming the option
    for beta in [-0.5, f64::NAN, cubecorr::refine::MAX_REANCHOR_EXTRAPOLATION + 1.0] {
        let e = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), None, &ZoomOutOptions { reanchor_extrapolation: beta, ..firm.clone() }, &p, "t");
        assert!(matches!(&e, Err(cubecorr::Error::InvalidOption { .. }) if e.as_ref().unwrap_err().to_string().contains("reanchor_extrapolation")), "{beta}: {e:?}");
    }
}

/// The mesh's smoothed mean curvature standardised (mean 0, standard deviation 1) and clamped to +-3, as the
/// pipeline's refinement descriptor.
fn standardised_curvature(mesh: &TriMesh) -> Vec<f64> {
    let curvature = smoothed_mean_curvature(mesh, CURVATURE_SMOOTHING).expect("curvature");
    let n = curvature.len() as f64;
    let mean = curvature.iter().sum::<f64>() / n;
    let spread = (curvature.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n).sqrt();
    curvature.iter().map(|x| ((x - mean) / spread).clamp(-3.0, 3.0)).collect()
}

#[test]
fn a_descriptor_term_pulls_the_refinement_off_misplaced_anchors() {
    // the set-up of `reanchored_passes_walk_away_from_misplaced_anchors` (anchors off by a rigid turn of
    // 0.25 rad, the truth the identity), one pass: a per-vertex descriptor that both copies share (the
    // smoothed mean curvature, standardised, as the pipeline's) pulls each vertex towards the vertices whose
    // descriptor is its own, which the turned anchors do not; weight 0 ignores it
    let TurnedAnchors { mesh, basis: b, unit, turned, forward, backward } = turned_anchors();
    let anchors = cubecorr::refine::Anchors { source: &turned, target: &unit.positions };
    let d = standardised_curvature(&mesh);
    let descriptors = Descriptors { source: &d, target: &d, dims: 1, capped: 1 };
    let one = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 20.0, reanchor_passes: 0, ..ZoomOutOptions::default() };
    let p = Progress::none();
    let run = |weight: f64, with: Option<Descriptors>| {
        let (f, bw) = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), with, &ZoomOutOptions { descriptor_weight: weight, ..one.clone() }, &p, "t").expect("pair");
        (f.vertices, bw.vertices)
    };
    let distances = |m: &(Vec<usize>, Vec<usize>)| (mean_distance(&mesh, &m.0), mean_distance(&mesh, &m.1));
    let without = run(0.0, Some(descriptors));
    assert_eq!(without, run(2.0, None), "weight 0 and no descriptors are the same refinement");
    let weights = [2.0, 5.0];
    let with: Vec<(f64, f64)> = weights.iter().map(|&w| distances(&run(w, Some(descriptors)))).collect();
    println!("mean distance to the identity after one pass, forward / backward: start {:.4} / {:.4}, without descriptors {:.4?}, with at weights {weights:?}: {with:.4?} sqrt(area)", mean_distance(&mesh, &forward), mean_distance(&mesh, &backward), distances(&without));
    // measured: 0.0054 / 0.0052 without, 0.0024 / 0.0022 at 2 (the pipeline's default), 0.0021 / 0.0018 at 5
    let plain = distances(&without);
    for (w, e) in weights.iter().zip(&with) {
        assert!(e.0 < 0.7 * plain.0 && e.1 < 0.7 * plain.1, "weight {w}: {e:?} against {plain:?}");
    }
    // descriptors of the wrong length and weights that are not finite and >= 0 are refused
    let short = Descriptors { source: &d[1..], target: &d, dims: 1, capped: 1 };
    let e = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), Some(short), &ZoomOutOptions { descriptor_weight: 2.0, ..one.clone() }, &p, "t");
    assert!(matches!(e, Err(cubecorr::Error::InvalidOption { .. })), "{e:?}");
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let e = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), Some(descriptors), &ZoomOutOptions { descriptor_weight: bad, ..one.clone() }, &p, "t");
        assert!(matches!(&e, Err(cubecorr::Error::InvalidOption { .. }) if e.as_ref().unwrap_err().to_string().contains("descriptor_weight")), "{bad}: {e:?}");
    }
    for bad in [0.0, -1.0, f64::NAN] {
        let e = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), Some(descriptors), &ZoomOutOptions { descriptor_cap: Some(bad), ..one.clone() }, &p, "t");
        assert!(matches!(&e, Err(cubecorr::Error::InvalidOption { .. }) if e.as_ref().unwrap_err().to_string().contains("descriptor_cap")), "{bad}: {e:?}");
    }
}

#[test]
fn descriptor_columns_past_the_capped_ones_count_only_in_the_first_passes() {
    // the set-up of `a_descriptor_term_pulls_the_refinement_off_misplaced_anchors`, three passes, with a
    // second descriptor column that the two copies do not share (seeded noise, a different draw on each):
    // with `descriptor_extra_passes` 0 it is never counted (the refinement of the first column alone, map
    // for map); counted in every pass it pulls the maps off the truth
    let TurnedAnchors { mesh, basis: b, unit, turned, forward, backward } = turned_anchors();
    let anchors = cubecorr::refine::Anchors { source: &turned, target: &unit.positions };
    let d = standardised_curvature(&mesh);
    let mut state = 0x2545f4914f6cdd1d_u64;
    let mut noise = || (next(&mut state) >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0;
    let (mut with_s, mut with_t) = (Vec::new(), Vec::new());
    for &x in &d {
        with_s.extend([x, noise()]);
        with_t.extend([x, noise()]);
    }
    let alone = Descriptors { source: &d, target: &d, dims: 1, capped: 1 };
    let two = Descriptors { source: &with_s, target: &with_t, dims: 2, capped: 1 };
    let opts = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 20.0, reanchor_passes: 2, descriptor_weight: 2.0, ..ZoomOutOptions::default() };
    let p = Progress::none();
    let run = |with: Descriptors, extra: usize| {
        let (f, bw) = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), Some(with), &ZoomOutOptions { descriptor_extra_passes: extra, ..opts.clone() }, &p, "t").expect("pair");
        (f.vertices, bw.vertices)
    };
    let first = run(alone, 0);
    assert_eq!(run(two, 0), first, "the noise column past the capped one counted with 0 extra passes");
    let distance = |m: &(Vec<usize>, Vec<usize>)| mean_distance(&mesh, &m.0) + mean_distance(&mesh, &m.1);
    let noisy = run(two, 3);
    println!("mean distance to the identity, forward + backward: the first column alone {:.4}, the noise counted in every pass {:.4} sqrt(area)", distance(&first), distance(&noisy));
    // measured: 0.0023 with the first column alone, 0.0277 with the noise counted in every pass
    assert!(distance(&noisy) > 1.5 * distance(&first), "{} against {}", distance(&noisy), distance(&first));
    // more capped columns than columns are refused
    let e = zoomout_pair(&b, &b, &forward, &backward, Some(anchors), Some(Descriptors { capped: 2, ..alone }), &opts, &p, "t");
    assert!(matches!(e, Err(cubecorr::Error::InvalidOption { .. })), "{e:?}");
}

#[test]
fn smoothed_moved_anchors_undo_scattered_errors() {
    // two copies of a shape (the truth is the identity) with the source anchors scattered as by a noisy
    // registration: vertex i anchored where a random walk of 3 edges from i ends. Strong anchors hold the
    // first pass to that noise; the re-anchored passes anchor each vertex where the previous pass sent it,
    // which keeps much of the noise, unless the moved anchors are smoothed over the mesh
    let mesh = creature(&CreatureParams::default(), 40);
    let b = basis(&mesh, 60);
    let unit = mesh.normalized_unit_area().0;
    // the forward map starts where the scattered anchors point
    let start = perturbed_identity(&mesh, 3, 0x9e3779b97f4a7c15);
    let scattered: Vec<_> = start.iter().map(|&j| unit.positions[j]).collect();
    let anchors = cubecorr::refine::Anchors { source: &scattered, target: &unit.positions };
    // the smoothing alone, without the extrapolation of the moved anchors
    let opts = ZoomOutOptions { k_start: 10, k_end: 60, step: 10, anchor_weight: 50.0, reanchor_weight: 50.0, reanchor_last_weight: 50.0, reanchor_passes: 3, reanchor_extrapolation: 0.0, ..ZoomOutOptions::default() };
    let p = Progress::none();
    let run = |smoothing: usize, passes: usize| {
        let o = ZoomOutOptions { reanchor_smoothing: smoothing, reanchor_passes: passes, ..opts.clone() };
        let (f, bw) = zoomout_pair(&b, &b, &start, &(0..mesh.vertex_count()).collect::<Vec<_>>(), Some(anchors), None, &o, &p, "t").expect("pair");
        (mean_distance(&mesh, &f.vertices), mean_distance(&mesh, &bw.vertices))
    };
    let (first, plain, smoothed) = (run(0, 0), run(0, 3), run(3, 3));
    println!(
        "mean distance to the identity, forward / backward: start {:.4}, first pass {first:.4?}, 3 passes {plain:.4?}, 3 passes smoothed {smoothed:.4?} sqrt(area)",
        mean_distance(&mesh, &start)
    );
    // measured: forward 0.0050 after the first pass, 0.0015 after 3 passes, 0.0003 smoothed; backward (it
    // looks among the scattered anchors) 0.0083, 0.0073, 0.0065
    assert!(smoothed.0 < 0.5 * plain.0, "forward: smoothed {smoothed:?} against {plain:?}");
    assert!(smoothed.1 < plain.1, "backward: smoothed {smoothed:?} against {plain:?}");
}

#[test]
fn zoomout_rejects_bad_input() {
    let mesh = creature(&CreatureParams::default(), 24);
    let b = basis(&mesh, 20);
    let n = mesh.vertex_count();
    let ok = ZoomOutOptions { k_start: 5, k_end: 20, step: 5, anchor_weight: 0.0, ..ZoomOutOptions::default() };
    assert!(zoomout(&b, &b, &vec![0; n - 1], None, &ok, &Progress::none(), "t").is_err());
    assert!(zoomout(&b, &b, &vec![n; n], None, &ok, &Progress::none(), "t").is_err());
    for bad in [
        ZoomOutOptions { step: 0, ..ok.clone() },
        ZoomOutOptions { k_start: 30, ..ok.clone() },
        ZoomOutOptions { k_start: 0, ..ok.clone() },
        ZoomOutOptions { reanchor_step: 0, ..ok.clone() },
        ZoomOutOptions { reanchor_weight: f64::NAN, ..ok.clone() },
        ZoomOutOptions { reanchor_weight: -1.0, ..ok.clone() },
        ZoomOutOptions { reanchor_last_weight: f64::INFINITY, ..ok.clone() },
        ZoomOutOptions { reanchor_last_weight: -1.0, ..ok.clone() },
        ZoomOutOptions { reanchor_passes: cubecorr::refine::MAX_REANCHOR_PASSES + 1, ..ok.clone() },
        ZoomOutOptions { reanchor_smoothing: cubecorr::refine::MAX_REANCHOR_SMOOTHING + 1, ..ok.clone() },
    ] {
        assert!(zoomout(&b, &b, &(0..n).collect::<Vec<_>>(), None, &bad, &Progress::none(), "t").is_err(), "{bad:?}");
    }
    let id: Vec<usize> = (0..n).collect();
    assert!(zoomout_pair(&b, &b, &id, &vec![0; n + 1], None, None, &ok, &Progress::none(), "t").is_err());
    assert!(zoomout_pair(&b, &b, &vec![n; n], &id, None, None, &ok, &Progress::none(), "t").is_err());
}

#[test]
fn refinement_improves_the_sample_pair() {
    // walk -> sit of the built-in sample (identity ground truth): the pipeline without and with the
    // refinement, the same registration underneath
    let (a, b) = (sample("creature-walk").expect("sample"), sample("creature-sit").expect("sample"));
    let base = MatchOptions { levels: vec![16, 32, 64], ..MatchOptions::default() };
    let mut means = Vec::new();
    // one pass by 10 (the tenth session's refinement), the maps apart and together, then the default
    let one_pass = ZoomOutOptions { step: 10, descent_from: 60, reanchor_passes: 0, ..ZoomOutOptions::default() };
    let independent = ZoomOutOptions { bidirectional: false, ..one_pass.clone() };
    for (refinement, zoomout) in [
        (Refinement::None, ZoomOutOptions::default()),
        (Refinement::Zoomout, independent),
        (Refinement::Zoomout, one_pass),
        (Refinement::Zoomout, ZoomOutOptions::default()),
    ] {
        let r = run(&a, &b, &MatchOptions { refinement, zoomout: zoomout.clone(), ..base.clone() }, &Progress::none()).expect("run");
        let e = evaluate_forward(&b, &r.forward, &vec![false; a.vertex_count()], &GroundTruth::Identity, &Progress::none())
            .expect("evaluate");
        println!("{refinement:?} (bidirectional {}, re-anchored passes {}): mean NGE {:.4} p95 {:.4} p99 {:.4}, changed {:?}", zoomout.bidirectional, zoomout.reanchor_passes, e.all.mean, e.all.p95, e.all.p99, r.report.refinement_changed);
        means.push((e.all.mean, e.all.p99));
    }
    // measured (anchor weight 5, 200 eigenfunctions): mean 0.0133 -> 0.0030 (one pass, maps refined apart) /
    // 0.0026 (together) / 0.0024 (together, four re-anchored passes), p99 0.044 -> 0.025 / 0.022 / 0.021
    // (without the anchors p99 rose to 0.16: parts of a leg went to the mirror leg). The re-anchored passes
    // are measured with the maps refined together: refined apart, they raise p99 (docs/registration.md
    // section 19).
    for refined in &means[1..] {
        assert!(refined.0 < 0.6 * means[0].0, "mean NGE (none, apart, together) {means:?}");
        assert!(refined.1 < means[0].1, "p99 NGE (none, apart, together) {means:?}");
    }
}

#[test]
fn the_symmetric_search_brings_the_maps_nearer_to_each_others_inverse() {
    // walk -> sit of the built-in sample (identity ground truth), the default refinement with its searches
    // by both directions' residuals and by the forward residual alone, the same registration underneath:
    // searched by both, the forward and backward maps are nearer to each other's inverse. Without the
    // descriptor term (docs/registration.md section 43), as the search was measured: with it (the default)
    // the round trip here is 0.00032 by the forward residual and 0.00036 by both, and the mean NGE 0.0010 and
    // 0.0019, so the term does this pair more good than the search by both residuals does
    let (a, b) = (sample("creature-walk").expect("sample"), sample("creature-sit").expect("sample"));
    let base = MatchOptions { levels: vec![16, 32, 64], ..MatchOptions::default() };
    assert!(base.zoomout.symmetric_search, "on by default");
    let mut seen = Vec::new();
    for symmetric_search in [false, true] {
        let zoomout = ZoomOutOptions { symmetric_search, descriptor_weight: 0.0, ..ZoomOutOptions::default() };
        let r = run(&a, &b, &MatchOptions { zoomout, ..base.clone() }, &Progress::none()).expect("run");
        let e = evaluate_forward(&b, &r.forward, &vec![false; a.vertex_count()], &GroundTruth::Identity, &Progress::none())
            .expect("evaluate");
        let bij = r.report.bijectivity;
        println!(
            "symmetric search {symmetric_search}: mean NGE {:.4} p99 {:.4}, round trip mean {:.4} max {:.4}, target vertices hit {:.3}",
            e.all.mean, e.all.p99, bij.round_trip_mean, bij.round_trip_max, bij.target_vertices_hit
        );
        seen.push((e.all.mean, bij.round_trip_mean, bij.target_vertices_hit));
    }
    // measured: round trip 0.00061 -> 0.00049 sqrt(area), target vertices hit 0.974 -> 0.977; the mean NGE
    // 0.0022 -> 0.0025, both under an eighth of the mean edge length (0.019 sqrt(area); the accuracy on real pairs:
    // docs/registration.md section 35)
    println!("target mean edge length {:.4} sqrt(area)", b.mean_edge_length() / b.area().sqrt());
    let (plain, symmetric) = (seen[0], seen[1]);
    assert!(symmetric.1 < 0.85 * plain.1, "round trip (forward residual, both) {seen:?}");
    assert!(symmetric.2 > plain.2, "target vertices hit (forward residual, both) {seen:?}");
}
