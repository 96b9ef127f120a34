//! Rotation-candidate selection on real, nearly symmetric pairs (TOSCA-5k humans, read from
//! ../shared/data; skipped with a message when absent). On these pairs the alignment returns the right
//! rotation and a half turn about the body axis; choosing by signal residual alone kept the half turn
//! (mean NGE 0.36 and 0.38), the default criterion keeps the right one (measured 0.021 and 0.025 with the
//! refinement; docs/registration.md section 6). On horse14 -> horse7 the extremities point to the wrong candidate
//! (mean NGE 0.655) and the geodesic distortion of the refined maps overrides them (section 11). victoria17
//! shows two extremities (arms along the body), too few for them to decide: there the smallest refined
//! distortion does (section 12). The default since section 14 keeps the candidate whose refined maps carry
//! the smoothed mean curvature best; victoria12 -> victoria17 is a pair where every earlier rule kept the
//! half turn. victoria1 -> victoria7 has a single alignment candidate, the wrong one: the half turns
//! (`MatchOptions::half_turns`, section 15) mend it, and their gate (section 16) registers none on cat0 ->
//! cat1. michael11 -> michael16 needs a quarter turn (`MatchOptions::quarter_turns`, off by default, section
//! 29), which the refined distortion witnesses; on cat10 -> cat9 it does not, and the quarter turn the
//! curvature prefers is refused. On Sumner lion-05 -> lion-04 the re-registration's curvature agreement
//! prefers maps whose HKS agreement fell past its bound, and they are refused (section 36); fused with the
//! first maps (`MatchOptions::reregister_fusion`, on by default) the refused start mends the pair (section
//! 40); at the default threshold a fused start also lowers lion-06 -> lion-04 (section 42). On TOSCA cat1 ->
//! cat9 the maps' HKS agreement is under the thorough refinement's gate, which mends its head (section 46). Run:
//! `cargo test --test selection -- --nocapture`.

use std::path::PathBuf;

use cubecorr::eval::GroundTruth;
use cubecorr::evaluate::evaluate_forward;
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::pipeline::{run, MatchOptions, SelectionCriterion, STAGE_POLISH, STAGE_REFINEMENT, STAGE_THOROUGH};
use cubecorr::refine::ZoomOutOptions;
use cubecorr::{Progress, TriMesh};

fn tosca(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/tosca5k")).join(rel)
}

fn load(name: &str) -> Option<TriMesh> {
    let p = tosca(&format!("{name}.off"));
    if !p.exists() {
        println!("{} not found, skipping", p.display());
        return None;
    }
    Some(read_mesh_file(&p, &ReadOptions::default()).expect("read").mesh)
}

/// The defaults with the re-registration from the refined maps off. It runs after the candidate
/// selection and never changes the kept candidate; these tests are of the selection, their NGE bounds were
/// measured before the re-registration existed (docs/registration.md sections 14-16), and without it the
/// TOSCA pairs over its gate cost one to six registrations less each.
fn selection_options() -> MatchOptions {
    MatchOptions { reregister_gate: None, ..MatchOptions::default() }
}

/// Matches `a -> b` with [`selection_options`]; returns the report and the mean NGE (`None` without the
/// data).
fn match_pair(a: &str, b: &str) -> Option<(cubecorr::pipeline::MatchReport, f64)> {
    match_pair_with(a, b, &selection_options())
}

/// [`match_pair`] with other options.
fn match_pair_with(a: &str, b: &str, options: &MatchOptions) -> Option<(cubecorr::pipeline::MatchReport, f64)> {
    match_pair_nge(a, b, options, &Progress::none()).map(|(report, mean, _)| (report, mean))
}

/// [`match_pair_with`] reporting to `progress`, returning the report, the mean and the p99 NGE over every
/// ground-truth row.
fn match_pair_nge(a: &str, b: &str, options: &MatchOptions, progress: &Progress) -> Option<(cubecorr::pipeline::MatchReport, f64, f64)> {
    let (Some(src), Some(tgt)) = (load(a), load(b)) else { return None };
    let rd = |n: &str| std::fs::read_to_string(tosca(&format!("corres/{n}.vts"))).expect("vts");
    let truth = GroundTruth::from_vts(&rd(a), &rd(b)).expect("ground truth");
    let r = run(&src, &tgt, options, progress).expect("match");
    let border = vec![false; r.forward.len()];
    let e = evaluate_forward(&tgt, &r.forward, &border, &truth, &Progress::none()).expect("evaluate");
    Some((r.report, e.all.mean, e.all.p99))
}

fn check_pair(a: &str, b: &str) {
    let Some((report, mean)) = match_pair(a, b) else { return };
    let rep = &report;
    println!(
        "{a} -> {b}: {} candidates (angle, residual, extremity mismatch) {:?}, kept {}; mean NGE {:.4}",
        rep.candidates.len(),
        rep.candidates.iter().map(|c| (c.angle_degrees.round(), c.selection_score, c.extremity_mismatch)).collect::<Vec<_>>(),
        rep.chosen,
        mean
    );
    assert!(rep.candidates.len() >= 2, "the pair no longer exercises the selection: {} candidate", rep.candidates.len());
    // the half turn gives 0.36-0.38; the right candidate 0.07-0.09
    assert!(mean < 0.15, "{a} -> {b}: mean NGE {mean} (the half-turn candidate was kept?)");
}

#[test]
fn david0_to_david1_keeps_the_right_candidate() {
    check_pair("david0", "david1");
}

#[test]
fn michael13_to_michael18_keeps_the_right_candidate() {
    check_pair("michael13", "michael18");
}

/// The candidates with the smallest extremity mismatch and with the smallest refined distortion.
fn smallest_mismatch_and_distortion(rep: &cubecorr::pipeline::MatchReport) -> (usize, usize) {
    let by = |f: fn(&cubecorr::pipeline::CandidateReport) -> f64| {
        (0..rep.candidates.len()).min_by(|&a, &b| f(&rep.candidates[a]).total_cmp(&f(&rep.candidates[b]))).expect("candidates")
    };
    (by(|c| c.extremity_mismatch), by(|c| c.refined_distortion))
}

/// The rule of docs/registration.md sections 11 and 12 (the default before section 14).
fn extremities_or_refined_distortion() -> MatchOptions {
    MatchOptions { selection: SelectionCriterion::ExtremitiesOrRefinedDistortion, ..selection_options() }
}

#[test]
fn horse14_to_horse7_is_decided_by_the_refined_distortion() {
    let Some((rep, mean)) = match_pair_with("horse14", "horse7", &extremities_or_refined_distortion()) else { return };
    let (by_extremities, by_distortion) = smallest_mismatch_and_distortion(&rep);
    println!(
        "horse14 -> horse7: (extremity mismatch, refined distortion) {:?}, kept {}; mean NGE {mean:.4}",
        rep.candidates.iter().map(|c| (c.extremity_mismatch, c.refined_distortion)).collect::<Vec<_>>(),
        rep.chosen
    );
    // measured: mismatches 0.098 / 0.082, refined distortions 0.048 / 0.110; kept 0, mean NGE 0.023 (the other
    // candidate gives 0.655)
    assert!(rep.candidates.len() >= 2, "the pair no longer exercises the selection");
    assert_ne!(by_extremities, by_distortion, "the extremities and the distortion agree: the pair no longer exercises the override");
    assert_eq!(rep.chosen, by_distortion);
    assert!(mean < 0.1, "horse14 -> horse7: mean NGE {mean}");
}

#[test]
fn victoria1_to_victoria17_has_too_few_extremities_to_decide() {
    let Some((rep, mean)) = match_pair_with("victoria1", "victoria17", &extremities_or_refined_distortion()) else { return };
    let (by_extremities, by_distortion) = smallest_mismatch_and_distortion(&rep);
    let mut d: Vec<f64> = rep.candidates.iter().map(|c| c.refined_distortion).collect();
    d.sort_by(f64::total_cmp);
    println!(
        "victoria1 -> victoria17: extremities {:?}, (extremity mismatch, refined distortion) {:?}, kept {}; mean NGE {mean:.4}",
        rep.extremity_counts,
        rep.candidates.iter().map(|c| (c.extremity_mismatch, c.refined_distortion)).collect::<Vec<_>>(),
        rep.chosen
    );
    // measured: extremities 3 and 2, mismatches 0.079 / 0.186, refined distortions 0.027 /
    // 0.024 (not decisive); kept 1, mean NGE 0.036 (candidate_lab: the candidate of the smaller mismatch gives
    // 0.515)
    assert!(rep.candidates.len() >= 2, "the pair no longer exercises the selection");
    let (s, t) = rep.extremity_counts.expect("extremities looked for");
    assert!(s.min(t) < cubecorr::pipeline::MIN_DECIDING_EXTREMITIES, "extremities {s} / {t}: enough to decide");
    assert!(d[1] <= cubecorr::pipeline::DECISIVE_DISTORTION_RATIO * d[0], "the distortion is decisive by itself");
    assert_ne!(by_extremities, by_distortion, "the extremities and the distortion agree: the pair no longer exercises the rule");
    assert_eq!(rep.chosen, by_distortion);
    assert!(mean < 0.1, "victoria1 -> victoria17: mean NGE {mean}");
}

#[test]
fn victoria12_to_victoria17_is_decided_by_the_mean_curvature() {
    // every earlier rule keeps the half turn here: residual 0.025 / 0.053, extremity mismatch 0.100 / 0.097 (a
    // tie, decided by the residual), refined distortion 0.031 / 0.032; the curvature correlations through the
    // refined maps are 0.894 / 0.966 (candidate_lab; mean NGE 0.517 / 0.024)
    let Some((rep, mean)) = match_pair("victoria12", "victoria17") else { return };
    let by = |f: fn(&cubecorr::pipeline::CandidateReport) -> f64| {
        (0..rep.candidates.len()).max_by(|&a, &b| f(&rep.candidates[a]).total_cmp(&f(&rep.candidates[b]))).expect("candidates")
    };
    println!(
        "victoria12 -> victoria17: (residual, curvature correlation) {:?}, kept {}; mean NGE {mean:.4}",
        rep.candidates.iter().map(|c| (c.selection_score, c.curvature_correlation)).collect::<Vec<_>>(),
        rep.chosen
    );
    assert!(rep.candidates.len() >= 2, "the pair no longer exercises the selection");
    let by_residual = by(|c| -c.selection_score);
    assert_eq!(rep.chosen, by(|c| c.curvature_correlation));
    assert_ne!(rep.chosen, by_residual, "the residual agrees: the pair no longer exercises the curvature");
    assert!(mean < 0.1, "victoria12 -> victoria17: mean NGE {mean}");
}

#[test]
fn victoria1_to_victoria7_is_mended_by_half_turn_candidates() {
    // the alignment offers one rotation, 180 deg from the one that best carries the ground truth (mean NGE
    // 0.52 without half turns); its half turn about the target's HKS-weighted long axis is the right one,
    // passes the gate (rigid curvature correlation 0.115 below the best's; docs/registration.md section 16),
    // and the curvature correlation through the refined maps prefers it (candidate_lab: 0.951 against 0.906)
    let Some((rep, mean)) = match_pair("victoria1", "victoria7") else { return };
    println!(
        "victoria1 -> victoria7: (correlation, rigid curvature, refined curvature) {:?}, {} dropped, kept {}; mean NGE {mean:.4}",
        rep.candidates.iter().map(|c| (c.candidate.correlation, c.rigid_curvature_correlation, c.curvature_correlation)).collect::<Vec<_>>(),
        rep.half_turns_dropped,
        rep.chosen
    );
    assert!(rep.candidates.len() >= 2, "no half turn was added");
    let floor = rep.candidates[0].rigid_curvature_correlation - rep.options.half_turn_margin;
    let half_turns = rep.candidates.iter().filter(|c| c.half_turn);
    assert!(half_turns.clone().count() >= 1 && half_turns.clone().all(|c| c.rigid_curvature_correlation >= floor), "a half turn under the gate was registered");
    assert!(rep.candidates[rep.chosen].half_turn, "the kept candidate is not a half turn");
    assert!(mean < 0.1, "victoria1 -> victoria7: mean NGE {mean}");
    // without half turns the single candidate is the wrong match
    let off = MatchOptions { half_turns: false, ..selection_options() };
    let Some((rep_off, mean_off)) = match_pair_with("victoria1", "victoria7", &off) else { return };
    assert_eq!(rep_off.candidates.len(), 1);
    assert!(mean_off > 0.3, "victoria1 -> victoria7 no longer needs the half turns: mean NGE {mean_off}");
}

/// [`selection_options`] with the quarter turns on and the second gate opened to 0.25, as docs/registration.md
/// section 29 measured them.
fn quarter_turn_options() -> MatchOptions {
    MatchOptions { quarter_turns: true, half_turn_coarse_margin: 0.25, ..selection_options() }
}

/// Matches `a -> b` with [`quarter_turn_options`] and prints every candidate's scores.
fn match_with_quarter_turns(a: &str, b: &str) -> Option<(cubecorr::pipeline::MatchReport, f64)> {
    let (rep, mean) = match_pair_with(a, b, &quarter_turn_options())?;
    println!(
        "{a} -> {b}: (quarter turn, rigid curvature, coarse curvature, refined curvature, refined distortion) {:?}, kept {}, refused {}; mean NGE {mean:.4}",
        rep.candidates
            .iter()
            .map(|c| (c.quarter_turn, c.rigid_curvature_correlation, c.coarse_curvature_correlation, c.curvature_correlation, c.refined_distortion))
            .collect::<Vec<_>>(),
        rep.chosen,
        rep.quarter_turn_refused
    );
    Some((rep, mean))
}

#[test]
fn michael11_to_michael16_is_mended_by_a_quarter_turn() {
    // no alignment candidate and no half turn is right here (mean NGE 0.44 and more through their refined
    // coarse maps); the rotation that best carries the ground truth is 94 deg from the best candidate about
    // the target's first weighted principal axis, and the +90 deg quarter turn about it is 11 deg from that
    // one (candidate_lab with QUARTER_TURNS and ORACLE; docs/registration.md section 29). It passes the first
    // gate (rigid curvature correlation 0.446 against 0.625), is 0.208 below the largest coarse correlation,
    // so the second gate must be opened to 0.25 for it, and then the selection keeps it (0.844 against 0.806)
    let quarter = quarter_turn_options();
    let Some((rep, mean)) = match_with_quarter_turns("michael11", "michael16") else { return };
    let kept = &rep.candidates[rep.chosen];
    assert!(kept.quarter_turn && !kept.half_turn, "the kept candidate is not a quarter turn");
    // the geodesic distortion of its refined maps witnesses it (0.056 against 0.127 and more, measured)
    assert!(!rep.quarter_turn_refused);
    assert!(kept.refined_distortion.is_finite(), "the kept quarter turn's distortion was not measured");
    assert!(rep.candidates.iter().all(|c| c.refined_distortion.is_nan() || c.refined_distortion >= kept.refined_distortion), "a candidate distorts less than the kept one");
    let floor = rep.candidates[0].rigid_curvature_correlation - rep.options.half_turn_margin;
    assert!(rep.candidates.iter().filter(|c| c.quarter_turn || c.half_turn).all(|c| c.rigid_curvature_correlation >= floor), "a turn under the gate was registered");
    assert!(mean < 0.08, "michael11 -> michael16: mean NGE {mean}");
    // without quarter turns the same gates keep a wrong match
    let without = MatchOptions { quarter_turns: false, ..quarter };
    let Some((rep_off, mean_off)) = match_pair_with("michael11", "michael16", &without) else { return };
    assert!(rep_off.candidates.iter().all(|c| !c.quarter_turn));
    assert!(mean_off > 0.3, "michael11 -> michael16 no longer needs the quarter turns: mean NGE {mean_off}");
}

#[test]
fn cat10_to_cat9_refuses_a_quarter_turn_the_distortion_does_not_witness() {
    // on the quadrupeds the selection's curvature correlations (about 0.5) cannot choose among turns about
    // the body's long axis: here it prefers a quarter turn (0.570 against 0.491 for the best other candidate,
    // measured) whose refined maps distort 0.175 against 0.067 for the best alignment candidate; kept, it gave
    // mean NGE 0.431 end to end (docs/registration.md section 29). The distortion refuses it.
    let Some((rep, mean)) = match_with_quarter_turns("cat10", "cat9") else { return };
    let by_curvature = (0..rep.candidates.len())
        .filter(|&i| rep.candidates[i].curvature_correlation.is_finite())
        .max_by(|&a, &b| rep.candidates[a].curvature_correlation.total_cmp(&rep.candidates[b].curvature_correlation))
        .expect("scored candidates");
    assert!(rep.candidates[by_curvature].quarter_turn, "the curvature no longer prefers a quarter turn: the pair does not exercise the refusal");
    assert!(rep.quarter_turn_refused);
    assert!(!rep.candidates[rep.chosen].quarter_turn, "a quarter turn was kept");
    assert!(mean < 0.1, "cat10 -> cat9: mean NGE {mean}");
}

#[test]
fn the_gate_drops_half_turns_far_below_the_best() {
    // cat0 -> cat1: one alignment candidate, right (mean NGE 0.019); its half turns correlate the smoothed mean
    // curvature 0.46-0.68 worse than it before registration, beyond the margin of 0.25, so none is
    // registered and the pair costs what it cost without half turns
    let Some((rep, mean)) = match_pair("cat0", "cat1") else { return };
    println!("cat0 -> cat1: {} candidates, {} half turns dropped; mean NGE {mean:.4}", rep.candidates.len(), rep.half_turns_dropped);
    assert_eq!(rep.half_turns_dropped, 3);
    assert_eq!(rep.candidates.len(), 1);
    assert!(rep.candidates[0].rigid_curvature_correlation > 0.3, "{}", rep.candidates[0].rigid_curvature_correlation);
    assert!(mean < 0.05, "cat0 -> cat1: mean NGE {mean}");
    // a margin of 2 keeps every half turn (correlations lie in [-1, 1])
    let all = MatchOptions { half_turn_margin: 2.0, ..selection_options() };
    let Some((rep_all, _)) = match_pair_with("cat0", "cat1", &all) else { return };
    assert_eq!((rep_all.candidates.len(), rep_all.half_turns_dropped), (4, 0));
}

#[test]
fn the_second_gate_leaves_out_a_half_turn_after_the_coarse_levels() {
    // cat0 -> cat8: one half turn passes the first gate; through the coarse maps its curvature correlation
    // is about 0.49 below the alignment candidate's (half_turn_census), beyond the second margin of 0.15, so
    // the alignment candidate is kept without refining any maps for the selection
    let Some((rep, mean)) = match_pair("cat0", "cat8") else { return };
    println!(
        "cat0 -> cat8: (half turn, coarse curvature, refined curvature, left out) {:?}; mean NGE {mean:.4}",
        rep.candidates.iter().map(|c| (c.half_turn, c.coarse_curvature_correlation, c.curvature_correlation, c.left_after_coarse_levels)).collect::<Vec<_>>()
    );
    assert_eq!(rep.candidates.len(), 2, "the pair no longer exercises the second gate");
    let (kept, turn) = (&rep.candidates[0], &rep.candidates[1]);
    assert!(turn.half_turn && turn.left_after_coarse_levels && !kept.left_after_coarse_levels);
    assert!(turn.coarse_curvature_correlation < kept.coarse_curvature_correlation - rep.options.half_turn_coarse_margin);
    assert!(kept.curvature_correlation.is_nan() && turn.curvature_correlation.is_nan(), "maps were refined for the selection");
    assert_eq!(rep.chosen, 0);
    assert!(mean < 0.05, "cat0 -> cat8: mean NGE {mean}");
}

/// The Sumner meshes `a` and `b` (e.g. `cat-06`), or `None` (printed) when the data are not there.
fn sumner_pair(a: &str, b: &str) -> Option<(TriMesh, TriMesh)> {
    let path = |n: &str| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner")).join(format!("{n}.obj"));
    if !path(a).exists() || !path(b).exists() {
        println!("{} or {} not found, skipping", path(a).display(), path(b).display());
        return None;
    }
    let read = |n: &str| read_mesh_file(&path(n), &ReadOptions::default()).expect("read").mesh;
    Some((read(a), read(b)))
}

#[test]
fn the_rotation_polish_mends_a_far_off_rotation() {
    // Sumner cat-06 -> cat-07 (identity ground truth): the kept rotation is about 22 deg from the
    // ground-truth rotation and its coarse residual 0.87 is above the default gate of 0.5; the polish turns it by
    // about 18 deg (measured: mean NGE 0.087 -> 0.033, p99 0.41 -> 0.12; docs/registration.md section 17)
    let Some((src, tgt)) = sumner_pair("cat-06", "cat-07") else { return };
    let polish_fractions = std::cell::RefCell::new(Vec::new());
    let record = |stage: &str, f: f64| {
        if stage == STAGE_POLISH {
            polish_fractions.borrow_mut().push(f);
        }
        true
    };
    let mean_of = |options: &MatchOptions| {
        let r = run(&src, &tgt, options, &Progress::new(&record)).expect("match");
        let e = evaluate_forward(&tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
        (r.report, e.all.mean)
    };
    // the re-registration, the refinement's HKS columns and the thorough refinement off in both runs: each
    // mends much of the same rotation's map (docs/registration.md sections 24, 45 and 46: with the HKS
    // columns and no polish, measured 0.0160 against 0.0131 polished; with the thorough refinement and
    // without the HKS columns 0.0178 against 0.0135), and this test is of the polish
    let defaults = MatchOptions { reregister_gate: None, hks_descriptor_weight: 0.0, thorough_gate: None, ..MatchOptions::default() };
    let (plain, plain_mean) = mean_of(&MatchOptions { polish_gate: None, ..defaults.clone() });
    assert!(plain.polish.is_none(), "the polish was off");
    assert!(polish_fractions.borrow().is_empty());
    assert_eq!(MatchOptions::default().polish_gate, Some(0.5));
    let (polished, polished_mean) = mean_of(&defaults);
    let fractions = polish_fractions.borrow();
    assert!(fractions.windows(2).all(|w| w[0] <= w[1]) && fractions.first() == Some(&0.0) && fractions.last() == Some(&1.0), "polish progress {fractions:?}");
    let p = polished.polish.expect("polish report");
    println!("cat-06 -> cat-07: mean NGE {plain_mean:.4} -> {polished_mean:.4}; polish {p:?}");
    assert!(p.residual_before > 0.5 && p.residual_after < p.residual_before, "{p:?}");
    assert_eq!(p.trials, 1 + 6 * polished.options.polish_turns.len());
    assert!(p.degrees > 5.0, "turned {} deg", p.degrees);
    let (kept_fine, polished_fine) = p.fine_residuals.expect("a turn lowered the coarse residual");
    assert!(polished_fine < kept_fine, "the finest level kept the rotation: {p:?}");
    assert!(polished_mean < 0.05 && polished_mean < 0.6 * plain_mean, "mean NGE {plain_mean} -> {polished_mean}");
}

#[test]
fn the_rotation_polish_keeps_a_rotation_whose_full_registration_fits_better() {
    // Sumner lion-06 -> lion-07: a 10 deg turn lowers the coarse residual (0.592 -> 0.590), but the full
    // registration from it ends with a larger residual (0.528 against 0.495) and a worse map (measured: p99
    // NGE 0.17 -> 0.42 when it was taken); the check at the finest level keeps the rotation, so the map is
    // the one without the polish
    let Some((src, tgt)) = sumner_pair("lion-06", "lion-07") else { return };
    // the re-registration off in both runs, as in the test above
    let defaults = MatchOptions { reregister_gate: None, ..MatchOptions::default() };
    let plain = run(&src, &tgt, &MatchOptions { polish_gate: None, ..defaults.clone() }, &Progress::none()).expect("match");
    let polished = run(&src, &tgt, &defaults, &Progress::none()).expect("match");
    let p = polished.report.polish.clone().expect("polish report");
    println!("lion-06 -> lion-07: polish {p:?}");
    assert!(p.residual_before > 0.5 && p.residual_after < p.residual_before, "the pair no longer exercises the check: {p:?}");
    let (kept_fine, polished_fine) = p.fine_residuals.expect("fine residuals");
    assert!(polished_fine >= kept_fine && p.degrees == 0.0, "{p:?}");
    assert_eq!(polished.report.rotation, plain.report.rotation);
    assert_eq!(polished.forward_vertices, plain.forward_vertices, "the kept rotation's map differs from the plain run's");
}

#[test]
fn the_curvature_agreement_keeps_no_maps_whose_hks_agreement_fell_by_more_than_its_bound() {
    // Sumner lion-05 -> lion-04 (identity ground truth): the start from halfway raises the curvature
    // agreement by about 0.16 while the HKS agreement falls by 0.0189. Under the old bound of 0.02 those
    // maps were kept: mean NGE 0.0237 but p99 0.247, a patch sent astray; refused, the first maps stay
    // (measured 0.0328, p99 0.114; docs/registration.md section 36). Without the fusion of a failing start
    // (`reregister_fusion`), which mends that patch (see the next test), and without the refinement's
    // descriptor term, under which the pair's first maps no longer slide (section 43)
    let Some((src, tgt)) = sumner_pair("lion-05", "lion-04") else { return };
    let options = MatchOptions { reregister_fusion: None, ..without_descriptors() };
    let (rise, bound) = (options.reregister_curvature_rise.expect("on by default"), options.reregister_hks_tolerance);
    let r = run(&src, &tgt, &options, &Progress::none()).expect("match");
    let e = evaluate_forward(&tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
    let round = r.report.reregistration.first().expect("lion-05 -> lion-04 is over the re-registration gate");
    let (old, _) = round.agreements.expect("agreements of a re-registered round");
    println!("lion-05 -> lion-04: mean NGE {:.4}, p99 {:.4}; trials {:?}", e.all.mean, e.all.p99, round.trials);
    // the pair still exercises the bound: a start the curvature prefers clearly, whose HKS agreement fell
    // by more than the bound but by less than the old one
    let fall = |t: &cubecorr::pipeline::ReregistrationTrial| old.hks - t.agreement.hks;
    let between = round.trials.iter().find(|t| t.agreement.curvature - old.curvature > rise && fall(t) > bound && fall(t) <= 0.02);
    let refused = between.expect("no start raises the curvature agreement with the HKS agreement falling by 0.01-0.02");
    assert!(!refused.passes && !refused.kept && refused.fused_patches.is_none(), "{refused:?}");
    assert!(e.all.p99 < 0.15, "p99 NGE {} (the maps the curvature agreement prefers were kept?)", e.all.p99);
    assert!(e.all.mean < 0.04, "mean NGE {}", e.all.mean);
}

#[test]
fn a_refused_start_fused_with_the_first_maps_mends_lion05_to_lion04() {
    // the same pair with the defaults: each start that fails the keep test on its own is fused with the
    // round's first maps (`reregister_fusion`, 0.08 sqrt(area) by default); the patches where the two
    // disagree take the map that keeps the edge lengths better, and the fused maps take the test. Measured:
    // both starts fused and passing, the full step's kept (at 0.15: 2 patches, both from the first maps; at
    // 0.08: 24, 2 of them from the first maps); mean NGE 0.0328 -> 0.0112, p99 0.114 -> 0.064
    // (docs/registration.md sections 40-42). Without the refinement's descriptor term (section 43), with
    // which the pair needs no fusion (mean NGE 0.0085, p95 0.034)
    let Some((src, tgt)) = sumner_pair("lion-05", "lion-04") else { return };
    let options = without_descriptors();
    assert!(options.reregister_fusion.is_some(), "the fusion is on by default");
    let r = run(&src, &tgt, &options, &Progress::none()).expect("match");
    let e = evaluate_forward(&tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
    let round = r.report.reregistration.first().expect("lion-05 -> lion-04 is over the re-registration gate");
    println!("lion-05 -> lion-04 with the fusion: mean NGE {:.4}, p99 {:.4}; trials {:?}", e.all.mean, e.all.p99, round.trials);
    let kept = round.trials.iter().find(|t| t.kept).expect("a start is kept in the first round");
    let (patches, from_first) = kept.fused_patches.expect("the kept start was fused");
    assert!(0 < from_first && from_first <= patches, "{kept:?}");
    assert!(e.all.mean < 0.019, "mean NGE {} (the target is 0.019)", e.all.mean);
    assert!(e.all.p99 < 0.1, "p99 NGE {}", e.all.p99);
}

#[test]
fn a_fused_start_with_a_shorter_round_trip_lowers_lion06_to_lion04() {
    // Sumner lion-06 -> lion-04, the pair with the longest tail of the Sumner set: every re-registered start
    // fails the keep test on its own, and fused at 0.15 sqrt(area) too (mean NGE 0.0567, p99 0.175). At the
    // default 0.08 the first maps' slide is disputed as well, patch by patch, and the full step's fused maps
    // pass for a shorter round trip without an HKS fall (0.00680 -> 0.00626; measured: 6 patches, 4 from
    // the first maps; mean NGE 0.0472, p99 0.149; docs/registration.md section 42). Without the
    // refinement's descriptor term (section 43), which mends the slide itself (mean NGE 0.0079, p95 0.029)
    let Some((src, tgt)) = sumner_pair("lion-06", "lion-04") else { return };
    let r = run(&src, &tgt, &without_descriptors(), &Progress::none()).expect("match");
    let e = evaluate_forward(&tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
    let round = r.report.reregistration.first().expect("lion-06 -> lion-04 is over the re-registration gate");
    println!("lion-06 -> lion-04: mean NGE {:.4}, p99 {:.4}; trials {:?}", e.all.mean, e.all.p99, round.trials);
    let kept = round.trials.iter().find(|t| t.kept).expect("a start is kept in the first round");
    let (patches, from_first) = kept.fused_patches.expect("the kept start was fused");
    assert!(0 < from_first && from_first < patches, "{kept:?}");
    assert!(e.all.mean < 0.052, "mean NGE {} (0.0567 with the fusion at 0.15)", e.all.mean);
    assert!(e.all.p99 < 0.16, "p99 NGE {} (0.175 with the fusion at 0.15)", e.all.p99);
}

/// The defaults without the refinement's descriptor term (`zoomout.descriptor_weight` 0, the refinement
/// up to the thirty-fifth session), for the tests of the re-registration's rules on the pairs whose first
/// maps slid before it.
fn without_descriptors() -> MatchOptions {
    let defaults = MatchOptions::default();
    MatchOptions { zoomout: ZoomOutOptions { descriptor_weight: 0.0, ..defaults.zoomout.clone() }, ..defaults }
}

/// Mean and p99 NGE of the pipeline's forward map of `src -> tgt` with `options` (identity ground truth).
fn forward_nge(src: &TriMesh, tgt: &TriMesh, options: &MatchOptions) -> (f64, f64) {
    let r = run(src, tgt, options, &Progress::none()).expect("match");
    let e = evaluate_forward(tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
    (e.all.mean, e.all.p99)
}

#[test]
fn the_curvature_descriptor_mends_the_slide_of_lion04_to_lion06() {
    // Sumner lion-04 -> lion-06, the last Sumner pair with a p99 over 0.15 before the refinement's
    // descriptor term: the registration slides much of the shape (mean NGE 0.125 unrefined), and the
    // spectral coordinates and anchors keep the slide (0.0476, p99 0.151), while the curvature, whose
    // agreement through those maps is 0.689 against 0.974 at the ground truth, pulls the refinement back
    // (measured at the defaults: 0.0083, p99 0.056; docs/registration.md section 43)
    let Some((src, tgt)) = sumner_pair("lion-04", "lion-06") else { return };
    let defaults = MatchOptions::default();
    assert!(defaults.zoomout.descriptor_weight > 0.0 && defaults.selection_zoomout.descriptor_weight == 0.0, "on in the refinement, off in the selection");
    let (mean, p99) = forward_nge(&src, &tgt, &defaults);
    let (mean_off, p99_off) = forward_nge(&src, &tgt, &without_descriptors());
    println!("lion-04 -> lion-06: mean NGE {mean:.4}, p99 {p99:.4} with the descriptor term, {mean_off:.4} / {p99_off:.4} without");
    assert!(mean < 0.015 && p99 < 0.1, "with the descriptor term: mean NGE {mean}, p99 {p99}");
    assert!(mean_off > 0.03, "without it the pair no longer slides ({mean_off}): the test no longer exercises the term");
}

#[test]
fn the_descriptor_cap_keeps_cat06_to_cat04_from_sliding() {
    // Sumner cat-06 -> cat-04: with the descriptor term counted in full by every search, a region of one
    // side of the body's front slides by about 0.05 sqrt(area) (measured: mean NGE 0.0459, p99 0.244);
    // with the descents counting at most one standard deviation squared (`descriptor_cap`, the default),
    // 0.0155 / 0.071 (without the term 0.0180 / 0.072; docs/registration.md section 43)
    let Some((src, tgt)) = sumner_pair("cat-06", "cat-04") else { return };
    let defaults = MatchOptions::default();
    let uncapped = MatchOptions { zoomout: ZoomOutOptions { descriptor_cap: None, ..defaults.zoomout.clone() }, ..defaults.clone() };
    let (mean, p99) = forward_nge(&src, &tgt, &defaults);
    let (mean_all, p99_all) = forward_nge(&src, &tgt, &uncapped);
    println!("cat-06 -> cat-04: mean NGE {mean:.4}, p99 {p99:.4} with the cap, {mean_all:.4} / {p99_all:.4} without");
    assert!(mean < 0.02 && p99 < 0.1, "with the cap: mean NGE {mean}, p99 {p99}");
    assert!(p99_all > 0.15, "without the cap nothing slides ({p99_all}): the test no longer exercises the cap");
}

/// `m` turned by `angle` radians about `axis`, scaled by `scale` and shifted by `shift`.
fn rigidly_moved(m: &TriMesh, axis: cubecorr::math::Vec3, angle: f64, scale: f64, shift: cubecorr::math::Vec3) -> TriMesh {
    let rot = cubecorr::math::Mat3::from_axis_angle(axis.normalize(), angle);
    m.transformed(|p| rot * p * scale + shift)
}

#[test]
fn lion04_to_lion06_keeps_the_right_candidate_under_a_rigid_motion() {
    // Sumner lion-04 -> lion-06 (identity ground truth): two alignment candidates whose refined curvature
    // correlations are a near tie, 0.5574 (right, mean NGE 0.051) and 0.5567 (wrong) as given. Turned by
    // 2.5 rad, scaled by 1.7 and shifted, the single scores are 0.548 against 0.561 and the selection
    // without nudges kept the wrong candidate (mean NGE 0.387; docs/registration.md section 30; two random
    // motions did the same; 4 of 6 seeded ones in section 31). The means over nudged copies
    // (`MatchOptions::selection_nudges`) put the right candidate 0.022-0.055 above the wrong one on all 8
    // copies measured (section 31). A pose and a size of the input should not decide the match. About
    // 100 s in the test profile.
    let Some((src, tgt)) = sumner_pair("lion-04", "lion-06") else { return };
    use cubecorr::math::Vec3;
    let moved = rigidly_moved(&src, Vec3::new(-0.6, 0.2, 0.9), 2.5, 1.7, Vec3::new(-1.0, 0.4, 2.0));
    let r = run(&moved, &tgt, &MatchOptions::default(), &Progress::none()).expect("match");
    let e = evaluate_forward(&tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
    let scores: Vec<(f64, f64)> = r.report.candidates.iter().map(|c| (c.curvature_correlation, c.nudged_curvature_correlation)).collect();
    println!("lion-04 moved -> lion-06: (refined curvature, nudged mean) {scores:?}, kept {}; mean NGE {:.4}", r.report.chosen, e.all.mean);
    let nudged = scores.iter().filter(|s| s.1.is_finite()).count();
    assert!(nudged >= 2, "the pair no longer exercises the nudges: {scores:?}");
    assert!(e.all.mean < 0.1, "a wrong match: mean NGE {:.3}, scores {scores:?}", e.all.mean);
}

#[test]
fn cat06_to_cat08_breaks_a_tie_of_the_nudged_scores_by_the_extremities() {
    // Sumner cat-06 -> cat-08 (identity ground truth): two alignment candidates whose refined curvature
    // correlations tie, before and after the nudges (the nudged means 0.0001-0.0049 apart on the 7 rigidly
    // moved copies measured), so the input's pose decided: 2 of 4 random motions kept the wrong one (mean NGE
    // 0.72-0.73; docs/registration.md section 31). The extremity mismatch tells them apart on every copy
    // (0.13-0.14 against 0.27) and is the tie-break (`MatchOptions::selection_tie_margin`). The motion below
    // (seed 1 of the measurements, rounded) has the single scores prefer the wrong candidate.
    let Some((src, tgt)) = sumner_pair("cat-06", "cat-08") else { return };
    use cubecorr::math::Vec3;
    let moved = rigidly_moved(&src, Vec3::new(0.8838, 0.0404, -0.4662), 1.81, 0.9937, Vec3::new(-0.101, 0.3032, 0.5774));
    let r = run(&moved, &tgt, &MatchOptions::default(), &Progress::none()).expect("match");
    let e = evaluate_forward(&tgt, &r.forward, &vec![false; r.forward.len()], &GroundTruth::Identity, &Progress::none()).expect("evaluate");
    let scores: Vec<(f64, f64, f64)> =
        r.report.candidates.iter().map(|c| (c.curvature_correlation, c.nudged_curvature_correlation, c.extremity_mismatch)).collect();
    println!(
        "cat-06 moved -> cat-08: (refined curvature, nudged mean, extremity mismatch) {scores:?}, kept {}, tie {}; mean NGE {:.4}",
        r.report.chosen, r.report.selection_tie, e.all.mean
    );
    assert!(r.report.selection_tie, "the pair no longer exercises the tie-break: {scores:?}");
    assert!(e.all.mean < 0.1, "a wrong match: mean NGE {:.3}, scores {scores:?}", e.all.mean);
}

#[test]
fn the_thorough_refinement_mends_the_head_of_cat1_to_cat9() {
    // TOSCA cat1 -> cat9: the registration leaves the head far off and the refinement's descents keep it
    // there (measured with the thorough refinement off: mean NGE 0.0380, p99 0.218, HKS agreement of the
    // maps 0.967); under the gate, the thorough refinement's exact first pass with the HKS columns at weight
    // 3 moves the head (0.0304, p99 0.144; docs/registration.md section 46)
    let defaults = MatchOptions::default();
    let Some(gate) = defaults.thorough_gate else { panic!("the thorough refinement should be on by default") };
    let off = MatchOptions { thorough_gate: None, ..defaults.clone() };
    let stages = std::cell::RefCell::new(Vec::new());
    let record = |stage: &str, f: f64| {
        stages.borrow_mut().push((stage.to_string(), f));
        true
    };
    let Some((report, mean, p99)) = match_pair_nge("cat1", "cat9", &defaults, &Progress::new(&record)) else { return };
    let Some((report_off, mean_off, p99_off)) = match_pair_nge("cat1", "cat9", &off, &Progress::none()) else { return };
    // the thorough refinement's progress comes last, rising to 1, with no earlier stage repeated after it
    let stages = stages.into_inner();
    let first = stages.iter().position(|(s, _)| s == STAGE_THOROUGH).expect("the thorough refinement reports progress");
    let thorough_fractions: Vec<f64> = stages[first..].iter().map(|(s, f)| if s == STAGE_THOROUGH { *f } else { f64::NAN }).collect();
    assert!(thorough_fractions.windows(2).all(|w| w[0] <= w[1]) && thorough_fractions.last() == Some(&1.0), "after the thorough refinement began: {:?}", &stages[first..]);
    let refinement = stages.iter().position(|(s, _)| s == STAGE_REFINEMENT).expect("the refinement reports progress");
    assert!(stages[refinement..].iter().all(|(s, _)| s != "maps"), "the maps stage reported again after the refinement");
    println!("cat1 -> cat9: mean NGE {mean:.4}, p99 {p99:.4}, thorough {:?}; off {mean_off:.4} / {p99_off:.4}", report.thorough);
    let before = report_off.agreement.expect("agreement").hks;
    assert!(before < gate && report_off.thorough.is_none(), "HKS agreement {before} against the gate {gate}");
    let thorough = report.thorough.expect("under the gate: the thorough refinement runs");
    assert!(thorough.kept && thorough.before == report_off.agreement.expect("agreement"), "{thorough:?}");
    assert!(thorough.after.hks > thorough.before.hks && thorough.after.curvature >= thorough.before.curvature);
    assert!(p99_off > 0.2, "off, p99 {p99_off}: the pair no longer exercises the thorough refinement");
    assert!(mean < 0.032 && p99 < 0.15, "with the thorough refinement: mean NGE {mean}, p99 {p99}");
}
