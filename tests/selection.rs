//! Rotation-candidate selection on real, nearly symmetric pairs (TOSCA-5k humans, read from
//! ../shared/data; skipped with a message when absent). On these pairs the alignment returns the right
//! rotation and a half turn about the body axis; choosing by signal residual alone kept the half turn
//! (mean NGE 0.36 and 0.38), the default extremity criterion keeps the right one (measured 0.081 and 0.071;
//! docs/registration.md section 6). Run: `cargo test --test selection -- --nocapture`.

use std::path::PathBuf;

use cubecorr::eval::GroundTruth;
use cubecorr::evaluate::evaluate_forward;
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::pipeline::{run, MatchOptions};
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

fn check_pair(a: &str, b: &str) {
    let (Some(src), Some(tgt)) = (load(a), load(b)) else { return };
    let rd = |n: &str| std::fs::read_to_string(tosca(&format!("corres/{n}.vts"))).expect("vts");
    let truth = GroundTruth::from_vts(&rd(a), &rd(b)).expect("ground truth");
    let r = run(&src, &tgt, &MatchOptions::default(), &Progress::none()).expect("match");
    let border = vec![false; r.forward.len()];
    let e = evaluate_forward(&tgt, &r.forward, &border, &truth, &Progress::none()).expect("evaluate");
    let rep = &r.report;
    println!(
        "{a} -> {b}: {} candidates (angle, residual, extremity mismatch) {:?}, kept {}; mean NGE {:.4}",
        rep.candidates.len(),
        rep.candidates.iter().map(|c| (c.angle_degrees.round(), c.selection_score, c.extremity_mismatch)).collect::<Vec<_>>(),
        rep.chosen,
        e.all.mean
    );
    assert!(rep.candidates.len() >= 2, "the pair no longer exercises the selection: {} candidate", rep.candidates.len());
    // the half turn gives 0.36-0.38; the right candidate 0.07-0.09
    assert!(e.all.mean < 0.15, "{a} -> {b}: mean NGE {} (the half-turn candidate was kept?)", e.all.mean);
}

#[test]
fn david0_to_david1_keeps_the_right_candidate() {
    check_pair("david0", "david1");
}

#[test]
fn michael13_to_michael18_keeps_the_right_candidate() {
    check_pair("michael13", "michael18");
}
