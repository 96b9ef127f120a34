//! End-to-end tests of `pipeline::run` on generated shapes (no external data): a known pose deformation is
//! recovered, identical inputs give the identity, rigid motions and scaling do not matter, runs are
//! deterministic, cancellation works. Small options (levels 16/32/64, 60 eigenpairs) keep the run time
//! modest. Run: `cargo test --test pipeline -- --nocapture` (prints the measured figures).

use cubecorr::eval::GroundTruth;
use cubecorr::evaluate::evaluate_forward;
use cubecorr::math::{Mat3, Vec3};
use cubecorr::mesh::generate::{creature, ground_truth_by_rest_position, pose, remeshed, sample, CreatureParams, Pose};
use cubecorr::pipeline::{prepare, prepare_pair, run, MatchOptions, MatchResult, Refinement};
use cubecorr::{Error, Progress, TriMesh};

/// Creature resolution of the small tests (about 1 250 vertices).
const RES: usize = 40;

fn small_options() -> MatchOptions {
    MatchOptions { levels: vec![16, 32, 64], hks_eigenpairs: 60, bandwidth: 32, ..MatchOptions::default() }
}

fn mean_nge(target: &TriMesh, r: &MatchResult, truth: &GroundTruth) -> (f64, f64) {
    let border = vec![false; r.forward.len()];
    let e = evaluate_forward(target, &r.forward, &border, truth, &Progress::none()).expect("evaluate");
    (e.all.mean, e.all.p95)
}

/// The creature walking and, remeshed (different connectivity), sitting, with the ground truth by nearest
/// rest position (for each vertex of the first, a vertex of the second).
fn remeshed_walk_sit() -> (TriMesh, TriMesh, GroundTruth) {
    let params = CreatureParams::default();
    let rest_a = creature(&params, RES);
    let rest_b = remeshed(&params, RES + 4, 3);
    let a = pose(&rest_a, &params, &Pose::walk());
    let b = pose(&rest_b, &params, &Pose::sit());
    let truth = GroundTruth::Pairs { src: (0..a.vertex_count()).collect(), tgt: ground_truth_by_rest_position(&rest_b, &rest_a) };
    (a, b, truth)
}

#[test]
fn recovers_a_known_pose_deformation() {
    // the built-in sample pair: walk -> sit, same connectivity (identity ground truth); skinning with
    // bending joints is a non-isometric deformation
    let (a, b) = (sample("creature-walk").expect("sample"), sample("creature-sit").expect("sample"));
    let o = MatchOptions { levels: vec![16, 32, 64], ..MatchOptions::default() };
    let r = run(&a, &b, &o, &Progress::none()).expect("run");
    let (mean, p95) = mean_nge(&b, &r, &GroundTruth::Identity);
    println!("creature walk -> sit ({} vertices): mean NGE {mean:.4}, p95 {p95:.4}", a.vertex_count());
    // measured 0.0138 (mean) / 0.034 (p95) with these options; the bound leaves room for numerical drift
    assert!(mean < 0.03, "mean NGE {mean}");
    assert!(p95 < 0.08, "p95 NGE {p95}");
}

#[test]
fn recovers_a_pose_deformation_across_remeshing() {
    // different connectivity: ground truth by nearest rest position
    let (a, b, truth) = remeshed_walk_sit();
    let r = run(&a, &b, &small_options(), &Progress::none()).expect("run");
    let (mean, p95) = mean_nge(&b, &r, &truth);
    println!("remeshed walk -> sit ({} -> {} vertices): mean NGE {mean:.4}, p95 {p95:.4}", a.vertex_count(), b.vertex_count());
    assert!(mean < 0.05, "mean NGE {mean}");
}

#[test]
fn reregistration_keeps_the_maps_with_the_shorter_round_trip_or_the_clearer_agreement() {
    // gate 0: the registration always runs again, from the rotation the refined maps imply and from
    // halfway to it; a start's maps pass when their mean round trip is shorter or the curvature agrees
    // clearly better through them (either way with the HKS not clearly worse), the passing start with the highest
    // curvature agreement is returned, and the report says which. With three rounds a further one runs only
    // after a kept one, from the maps it kept. A gate no rotation can pass (180 deg) changes nothing against
    // the re-registration off. The built-in sample pair (identity ground truth): with these options its
    // first two rounds kept the full step (both starts passed in the first) and the third was refused.
    let (a, b) = (sample("creature-walk").expect("sample"), sample("creature-sit").expect("sample"));
    let truth = GroundTruth::Identity;
    let fractions = std::cell::RefCell::new(Vec::new());
    let record = |stage: &str, f: f64| {
        if stage == cubecorr::pipeline::STAGE_REREGISTRATION {
            fractions.borrow_mut().push(f);
        }
        true
    };
    let steps = vec![1.0, 0.5];
    let always = run(&a, &b, &MatchOptions { reregister_gate: Some(0.0), reregister_rounds: 3, reregister_steps: steps.clone(), reregister_fusion: None, ..small_options() }, &Progress::new(&record)).expect("run");
    let fractions = fractions.into_inner();
    assert!(fractions.windows(2).all(|w| w[0] <= w[1]) && fractions.last() == Some(&1.0), "re-registration progress {fractions:?}");
    let rounds = &always.report.reregistration;
    assert!((1..=3).contains(&rounds.len()), "{} rounds", rounds.len());
    let (mean, _) = mean_nge(&b, &always, &truth);
    for (k, report) in rounds.iter().enumerate() {
        let (before, after) = (report.round_trips.0, report.round_trips.1.expect("re-registered at gate 0"));
        let (old, new) = report.agreements.expect("agreements of a re-registered round");
        println!(
            "round {k}: {:.2} deg, round trip {before:.4} -> {after:.4}, curvature {:.4} -> {:.4}, hks {:.4} -> {:.4}, kept {}",
            report.degrees, old.curvature, new.curvature, old.hks, new.hks, report.kept
        );
        for a in [old, new] {
            assert!((-1.0..=1.0).contains(&a.curvature) && (-1.0..=1.0).contains(&a.hks), "agreement {a:?}");
        }
        let (rise, tolerance) = (small_options().reregister_curvature_rise.expect("on by default"), small_options().reregister_hks_tolerance);
        // every start was tried, in order; each one's test against the round's first maps is the rule's
        assert_eq!(report.trials.iter().map(|t| t.step).collect::<Vec<_>>(), steps, "round {k}");
        for t in &report.trials {
            let agrees = t.agreement.curvature - old.curvature > rise && t.agreement.hks - old.hks >= -tolerance;
            // a shorter round trip passes unless the HKS agreement fell by more than its own tolerance
            let hks_fell = small_options().reregister_round_trip_hks_tolerance.is_some_and(|tol| t.agreement.hks - old.hks < -tol);
            let shorter = t.round_trip < before && !hks_fell;
            println!("  start {}: round trip {:.4}, curvature {:.4}, hks {:.4}, passes {}, kept {}", t.step, t.round_trip, t.agreement.curvature, t.agreement.hks, t.passes, t.kept);
            assert_eq!(t.passes, shorter || agrees, "round {k}, start {}", t.step);
            assert_eq!(t.fused_patches, None, "round {k}: no fusion unless asked for");
        }
        // the kept start is the passing one with the highest curvature agreement, and none is kept when none passes
        let passing: Vec<_> = report.trials.iter().filter(|t| t.passes).collect();
        let kept: Vec<_> = report.trials.iter().filter(|t| t.kept).collect();
        assert_eq!(report.kept, !passing.is_empty(), "round {k}");
        assert_eq!(kept.len(), usize::from(report.kept), "round {k}");
        if let [kept] = kept.as_slice() {
            assert!(kept.passes && passing.iter().all(|t| t.agreement.curvature <= kept.agreement.curvature), "round {k}");
        }
        let shown = report.reported_trial().expect("a trial per start");
        assert_eq!((shown.round_trip, shown.agreement), (after, new), "round {k}: the report shows another start");
        if k + 1 < rounds.len() {
            assert!(report.kept, "round {k} was refused but round {} ran", k + 1);
            assert_eq!(rounds[k + 1].round_trips.0, after, "round {} did not start from round {k}'s maps", k + 1);
        }
    }
    println!("mean NGE {mean:.4}");
    // with the fusion (docs/registration.md section 40): a start that passes on its own is left as it is,
    // a failing one is fused with the round's first maps and tested again (at 0.002 sqrt(area) the two maps'
    // small differences are disputed too, so the fusion has patches to decide)
    let fusing = MatchOptions { reregister_gate: Some(0.0), reregister_rounds: 3, reregister_steps: steps.clone(), reregister_fusion: Some(0.002), ..small_options() };
    let fused = run(&a, &b, &fusing, &Progress::none()).expect("run");
    let mut fused_any = false;
    for (k, report) in fused.report.reregistration.iter().enumerate() {
        for t in &report.trials {
            match t.fused_patches {
                None => assert!(t.passes, "round {k}, start {}: a failing start was not fused", t.step),
                Some((patches, from_first)) => {
                    assert!(from_first <= patches, "round {k}, start {}: {patches} / {from_first}", t.step);
                    assert!(from_first > 0 || !t.passes, "round {k}, start {}: passed with its own maps after failing", t.step);
                    fused_any |= from_first > 0;
                }
            }
        }
    }
    // the first round starts from the same maps with and without the fusion: a start that passed unfused is
    // the same start fused, one that failed was fused
    let (plain_first, fused_first) = (&rounds[0], fused.report.reregistration.first().expect("a first round"));
    assert_eq!(plain_first.round_trips.0, fused_first.round_trips.0, "the first round started from other maps");
    for (p, f) in plain_first.trials.iter().zip(&fused_first.trials) {
        if p.passes {
            assert_eq!((f.round_trip, f.agreement, f.passes, f.fused_patches), (p.round_trip, p.agreement, true, None), "start {}: passed, yet the fusion changed it", p.step);
        } else {
            assert!(f.fused_patches.is_some(), "start {}: failed unfused and was not fused", p.step);
        }
    }
    // and the rounds before the first failing start are the unfused run's
    let first_fail = rounds.iter().position(|r| r.trials.iter().any(|t| !t.passes)).unwrap_or(rounds.len());
    for k in 0..first_fail.min(fused.report.reregistration.len()) {
        let strip = |r: &cubecorr::pipeline::ReregistrationReport| r.trials.iter().map(|t| (t.round_trip, t.agreement, t.passes, t.kept)).collect::<Vec<_>>();
        assert_eq!(strip(&fused.report.reregistration[k]), strip(&rounds[k]), "round {k}: every start passed, yet the fusion changed it");
    }
    let (fused_mean, _) = mean_nge(&b, &fused, &truth);
    let first_trials = |r: &cubecorr::pipeline::ReregistrationReport| r.trials.iter().map(|t| t.passes).collect::<Vec<_>>();
    println!("with the fusion: mean NGE {fused_mean:.4}, first failing round {first_fail}, first round passes {:?}, patches fused: {fused_any}", first_trials(plain_first));
    assert!(fused_mean < 0.05, "mean NGE {fused_mean} with the fusion");
    let last = rounds.last().unwrap();
    let returned = if last.kept { last.round_trips.1.unwrap() } else { last.round_trips.0 };
    assert_eq!(always.report.bijectivity.round_trip_mean, returned);
    assert!(always.report.stage_seconds.iter().filter(|(stage, _)| stage == cubecorr::pipeline::STAGE_REREGISTRATION).count() == 1);
    assert!(mean < 0.05, "mean NGE {mean}");
    let off = run(&a, &b, &MatchOptions { reregister_gate: None, ..small_options() }, &Progress::none()).expect("run");
    let closed = run(&a, &b, &MatchOptions { reregister_gate: Some(180.0), reregister_rounds: 3, ..small_options() }, &Progress::none()).expect("run");
    assert_eq!(closed.forward_vertices, off.forward_vertices);
    assert_eq!(closed.backward_vertices, off.backward_vertices);
    let [closed] = closed.report.reregistration.as_slice() else { panic!("one report under a closed gate: {:?}", closed.report.reregistration) };
    assert!(closed.round_trips.1.is_none() && closed.agreements.is_none() && !closed.kept && closed.trials.is_empty());
    assert_eq!(closed.round_trips.0, off.report.bijectivity.round_trip_mean);
    assert!(off.report.reregistration.is_empty());
}

#[test]
fn identical_inputs_give_the_identity() {
    let params = CreatureParams::default();
    let a = pose(&creature(&params, RES), &params, &Pose::walk());
    let r = run(&a, &a, &small_options(), &Progress::none()).expect("run");
    let same = r.forward_vertices.iter().enumerate().filter(|(i, v)| *i == **v).count() as f64 / a.vertex_count() as f64;
    println!("identity: {:.2}% of vertices map to themselves", 100.0 * same);
    assert!(same >= 0.99, "only {:.2}% of vertices map to themselves", 100.0 * same);
}

#[test]
fn rigid_motion_and_scaling_do_not_change_the_result() {
    let params = CreatureParams::default();
    let rest = creature(&params, RES);
    let a = pose(&rest, &params, &Pose::walk());
    let b = pose(&rest, &params, &Pose::sit());
    let o = small_options();
    let base = run(&a, &b, &o, &Progress::none()).expect("run");
    let (m0, _) = mean_nge(&b, &base, &GroundTruth::Identity);
    let rot = Mat3::from_axis_angle(Vec3::new(0.3, -0.8, 0.5).normalize(), 1.1);
    let moved = a.transformed(|p| rot * p + Vec3::new(3.0, -2.0, 0.5));
    let scaled = a.transformed(|p| p * 7.5);
    for (name, src) in [("rigid motion", &moved), ("uniform scaling x7.5", &scaled)] {
        let r = run(src, &b, &o, &Progress::none()).expect("run");
        let (m, _) = mean_nge(&b, &r, &GroundTruth::Identity);
        println!("{name}: mean NGE {m:.5} vs {m0:.5}");
        assert!((m - m0).abs() < 1e-3, "{name} changed the mean NGE from {m0} to {m}");
    }
}

#[test]
fn runs_are_deterministic() {
    let params = CreatureParams::default();
    let rest = creature(&params, RES);
    let a = pose(&rest, &params, &Pose::walk());
    let b = pose(&rest, &params, &Pose::sit());
    let o = small_options();
    let r1 = run(&a, &b, &o, &Progress::none()).expect("run");
    let r2 = run(&a, &b, &o, &Progress::none()).expect("run");
    assert_eq!(r1.forward_vertices, r2.forward_vertices);
    assert_eq!(r1.backward_vertices, r2.backward_vertices);
    assert_eq!(r1.forward, r2.forward);
    assert_eq!(r1.report.chosen, r2.report.chosen);
}

#[test]
fn cancellation_returns_cancelled() {
    let params = CreatureParams::default();
    let a = creature(&params, RES);
    // cancel as soon as the optical flow starts (after sphere maps, HKS and alignment ran)
    let cancel = |stage: &str, _: f64| stage != "optical_flow";
    let r = run(&a, &a, &small_options(), &Progress::new(&cancel));
    assert!(matches!(r, Err(Error::Cancelled)), "expected Cancelled, got {:?}", r.err());
    let never = |_: &str, _: f64| false;
    assert!(matches!(run(&a, &a, &small_options(), &Progress::new(&never)), Err(Error::Cancelled)));
}

#[test]
fn the_channels_come_from_the_hks_eigenpairs_whatever_the_refinement_solves_for() {
    // the refinement's basis (zoomout.k_end = 120) is solved for with the HKS's 60 eigenpairs; the channels
    // use the first 60 only, so they equal those of a preparation without refinement (60 eigenpairs)
    let params = CreatureParams::default();
    let a = pose(&creature(&params, RES), &params, &Pose::walk());
    let mut o = small_options();
    o.zoomout.k_end = 120;
    let with = prepare(&a, &o, &Progress::none()).expect("prepare");
    let without = prepare(&a, &MatchOptions { refinement: Refinement::None, ..o.clone() }, &Progress::none()).expect("prepare");
    assert_eq!((with.eigenpairs.len(), without.eigenpairs.len()), (120, 60));
    let mut worst: f64 = 0.0;
    for (x, y) in with.channels.iter().zip(&without.channels) {
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        worst = worst.max(x.iter().zip(y).fold(0.0f64, |m, (p, q)| m.max((p - q).abs())) / scale);
    }
    println!("largest channel difference {worst:.2e} (relative to the channel's largest value)");
    assert!(worst < 1e-6, "channels differ by {worst}");
}

#[test]
fn preparing_a_pair_is_preparing_each_and_names_the_failing_shape() {
    let params = CreatureParams::default();
    let rest = creature(&params, RES);
    let (a, b) = (pose(&rest, &params, &Pose::walk()), pose(&rest, &params, &Pose::sit()));
    let o = small_options();
    let (pa, pb) = prepare_pair(&a, &b, &o, &Progress::none()).expect("pair");
    let (qa, qb) = (prepare(&a, &o, &Progress::none()).expect("a"), prepare(&b, &o, &Progress::none()).expect("b"));
    assert_eq!((&pa.sphere, &pa.channels, &pa.eigenpairs.values), (&qa.sphere, &qa.channels, &qa.eigenpairs.values));
    assert_eq!((&pb.sphere, &pb.channels, &pb.eigenpairs.values), (&qb.sphere, &qb.channels, &qb.eigenpairs.values));
    // an open mesh (one face removed) as either shape: that shape's own error
    let mut open = b.clone();
    open.faces.pop();
    let alone = prepare(&open, &o, &Progress::none()).expect_err("open").to_string();
    for (src, tgt) in [(&a, &open), (&open, &a)] {
        let e = prepare_pair(src, tgt, &o, &Progress::none()).expect_err("open").to_string();
        assert_eq!(e, alone);
    }
    // cancelled during the source's preparation: Cancelled, not a half-prepared pair
    let cancel = |stage: &str, _: f64| stage != "eigensolver";
    assert!(matches!(prepare_pair(&a, &b, &o, &Progress::new(&cancel)), Err(Error::Cancelled)));
}

#[test]
fn bad_options_are_errors() {
    assert!(MatchOptions::from_json(r#"{"alpha_per_level":[0.5,-1]}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"max_step":0}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"channel_weights":[[1,1]]}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"channels":"nope"}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"zoomout":{"k_end":5000}}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"selection_zoomout":{"step":0}}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"polish_gate":-1}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"selection_nudge_degrees":0}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"selection_nudge_degrees":45}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"selection_nudge_margin":-0.1}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"selection_nudges":33}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"selection_nudges":0}"#).is_ok());
    assert!(MatchOptions::from_json(r#"{"reregister_gate":-1}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"reregister_gate":3}"#).is_ok());
    assert!(MatchOptions::from_json(r#"{"reregister_rounds":0}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"reregister_rounds":6}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"reregister_gate":5,"reregister_rounds":3}"#).is_ok());
    // on by default, and null turns it off (README, docs/registration.md section 24)
    assert_eq!(MatchOptions::default().reregister_gate, Some(5.0));
    assert_eq!(MatchOptions::from_json(r#"{"reregister_gate":null}"#).expect("null is off").reregister_gate, None);
    // the agreement test of the re-registration (docs/registration.md section 25)
    assert_eq!(MatchOptions::default().reregister_curvature_rise, Some(0.005));
    assert_eq!(MatchOptions::from_json(r#"{"reregister_curvature_rise":null}"#).expect("null: the round trip alone").reregister_curvature_rise, None);
    assert!(MatchOptions::from_json(r#"{"reregister_curvature_rise":-0.1}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"reregister_curvature_rise":0.01,"reregister_hks_tolerance":0}"#).is_ok());
    assert!(MatchOptions::from_json(r#"{"reregister_hks_tolerance":-0.01}"#).is_err());
    // the HKS bound on a shorter round trip (docs/registration.md section 27)
    assert_eq!(MatchOptions::default().reregister_round_trip_hks_tolerance, Some(0.02));
    let unbounded = MatchOptions::from_json(r#"{"reregister_round_trip_hks_tolerance":null}"#).expect("null: the round trip alone");
    assert_eq!(unbounded.reregister_round_trip_hks_tolerance, None);
    assert!(MatchOptions::from_json(r#"{"reregister_round_trip_hks_tolerance":0.05}"#).is_ok());
    for bad in ["-0.01", "-1"] {
        assert!(MatchOptions::from_json(&format!(r#"{{"reregister_round_trip_hks_tolerance":{bad}}}"#)).is_err(), "{bad}");
    }
    // the starts of a round: fractions in (0, 1], distinct, 1 to 4 of them; the full and the half step by
    // default (docs/registration.md section 26)
    assert_eq!(MatchOptions::default().reregister_steps, vec![1.0, 0.5]);
    assert!(MatchOptions::from_json(r#"{"reregister_steps":[1.0,0.5]}"#).is_ok());
    for bad in ["[]", "[0]", "[1.5]", "[-0.5]", "[1,0.5,1]", "[1,0.75,0.5,0.25,0.125]"] {
        assert!(MatchOptions::from_json(&format!(r#"{{"reregister_steps":{bad}}}"#)).is_err(), "{bad}");
    }
    // the fusion of a re-registered start with the round's first maps (docs/registration.md section 40):
    // 0.08 sqrt(area) by default, a positive finite distance, or null for none
    assert_eq!(MatchOptions::default().reregister_fusion, Some(0.08));
    assert_eq!(MatchOptions::from_json(r#"{"reregister_fusion":null}"#).expect("null").reregister_fusion, None);
    assert!(MatchOptions::from_json(r#"{"reregister_fusion":0.3}"#).is_ok());
    for bad in ["0", "-0.1"] {
        assert!(MatchOptions::from_json(&format!(r#"{{"reregister_fusion":{bad}}}"#)).is_err(), "{bad}");
    }
    assert!(MatchOptions::from_json(r#"{"zoomout":{"reanchor_extrapolation":-0.5}}"#).is_err());
    // the HKS columns of the refinement's descriptor (docs/registration.md section 45): a finite weight >= 0
    assert!(MatchOptions::from_json(r#"{"hks_descriptor_weight":2,"zoomout":{"descriptor_extra_passes":7}}"#).is_ok());
    for bad in ["-1", "1e999"] {
        assert!(MatchOptions::from_json(&format!(r#"{{"hks_descriptor_weight":{bad}}}"#)).is_err(), "{bad}");
    }
    // the thorough refinement (docs/registration.md section 46): an HKS-agreement gate (finite, or null for
    // off) and a finite HKS weight >= 0
    assert!(MatchOptions::from_json(r#"{"thorough_gate":null,"thorough_hks_descriptor_weight":0}"#).is_ok());
    assert!(MatchOptions::from_json(r#"{"thorough_gate":0.98,"thorough_hks_descriptor_weight":3}"#).is_ok());
    for bad in [r#"{"thorough_gate":1e999}"#, r#"{"thorough_hks_descriptor_weight":-1}"#, r#"{"thorough_hks_descriptor_weight":1e999}"#] {
        assert!(MatchOptions::from_json(bad).is_err(), "{bad}");
    }
    assert!(MatchOptions::from_json(r#"{"polish_turns":[10,0]}"#).is_err());
    assert!(MatchOptions::from_json(r#"{"polish_gate":0.5,"polish_turns":[15]}"#).is_ok());
    assert!(MatchOptions::from_json(r#"{"channels":"hks","selection_levels":1}"#).is_ok());
}

#[test]
fn flow_device_is_reported_and_every_entry_gives_the_same_result() {
    use cubecorr::pipeline::{run_with, FlowDevice, FlowEngine};
    let params = CreatureParams::default();
    let rest = creature(&params, RES);
    let (a, b) = (pose(&rest, &params, &Pose::walk()), pose(&rest, &params, &Pose::sit()));
    let o = MatchOptions { levels: vec![16, 32], flow: FlowDevice::Cpu, ..small_options() };
    let r = run(&a, &b, &o, &Progress::none()).expect("run");
    assert_eq!(r.report.flow_device, "cpu");
    assert_eq!(r.report.flow_solves.0, 0);
    assert!(r.report.flow_solves.1 > 0);
    assert!(r.report.flow_notices.is_empty(), "{:?}", r.report.flow_notices);
    // The synchronous driver on an explicit CPU engine is the same pipeline.
    let mut engine = FlowEngine::cpu();
    let again = run_with(&a, &b, &o, &mut engine, &Progress::none()).expect("run_with");
    assert_eq!(again.forward_vertices, r.forward_vertices);
    assert_eq!(engine.solves(), r.report.flow_solves);
    // `auto` never fails: it runs the flow somewhere and says where.
    let auto = run(&a, &b, &MatchOptions { flow: FlowDevice::Auto, ..o }, &Progress::none()).expect("auto");
    println!("auto: device {}, adapter {:?}, notices {:?}", auto.report.flow_device, auto.report.flow_adapter, auto.report.flow_notices);
    assert!(auto.report.flow_device == "cpu" || auto.report.flow_device == "gpu");
    if auto.report.flow_device == "cpu" {
        assert!(!auto.report.flow_notices.is_empty(), "auto on the CPU must say why");
    }
}
