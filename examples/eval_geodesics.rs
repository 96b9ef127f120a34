//! Timings and figures of the evaluation module on real data (skips what is absent).
//!
//! `cargo run --release --example eval_geodesics`
//!
//! - Sumner cat-01 / cat-02 (7207 vertices): heat-method precomputation, NGE of an all-vertex map with
//!   identity ground truth (7207 distinct sources), heat vs fast marching on a one-ring-shifted map, NID;
//! - a TOSCA pair with `.vts` ground truth.

use std::path::Path;
use std::time::Instant;

use cubecorr::eval::{
    evaluate_vertex_map, nid, summarize, FastMarchingGeodesics, GeodesicSolver, GroundTruth, HeatGeodesics, HeatOptions,
    NidOptions,
};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::{Progress, TriMesh};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/");

fn load(rel: &str) -> Option<TriMesh> {
    let path = format!("{DATA}{rel}");
    match read_mesh_file(Path::new(&path), &ReadOptions::default()) {
        Ok(m) => Some(m.mesh),
        Err(e) => {
            println!("skipping {rel}: {e}");
            None
        }
    }
}

/// Each vertex mapped to its first one-ring neighbour (a map with errors of about one edge).
fn one_ring_shift(mesh: &TriMesh) -> Vec<usize> {
    let mut map: Vec<usize> = (0..mesh.vertex_count()).collect();
    let mut set = vec![false; mesh.vertex_count()];
    for &[a, b, _] in &mesh.faces {
        if !set[a] {
            map[a] = b;
            set[a] = true;
        }
    }
    map
}

fn main() -> cubecorr::Result<()> {
    if let (Some(a), Some(b)) = (load("sumner/cat-01.obj"), load("sumner/cat-02.obj")) {
        let t = Instant::now();
        let heat_a = HeatGeodesics::new(&a, &HeatOptions::default())?;
        let heat_b = HeatGeodesics::new(&b, &HeatOptions::default())?;
        println!("cat: {} vertices; heat precomputation (2 meshes) {:.3} s", b.vertex_count(), t.elapsed().as_secs_f64());
        let fm_b = FastMarchingGeodesics::new(&b)?;

        let identity: Vec<usize> = (0..b.vertex_count()).collect();
        let shifted = one_ring_shift(&b);
        let solvers: [&dyn GeodesicSolver; 2] = [&heat_b, &fm_b];
        for geo in solvers {
            let t = Instant::now();
            let e = evaluate_vertex_map(&b, geo, &identity, &GroundTruth::Identity, &Progress::none())?;
            let t_id = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let s = evaluate_vertex_map(&b, geo, &shifted, &GroundTruth::Identity, &Progress::none())?;
            let t_sh = t.elapsed().as_secs_f64();
            let sum = summarize(&s.errors);
            println!(
                "cat-02, {}: identity map NGE max {:.1e} ({:.2} s, {} fields); one-ring-shifted map mean NGE {:.5} median {:.5} p95 {:.5} ({:.2} s)",
                geo.method_name(),
                summarize(&e.errors).max,
                t_id,
                b.vertex_count(),
                sum.mean,
                sum.median,
                sum.p95,
                t_sh
            );
        }
        // Straight-line length of the shifted edges, normalised, for comparison.
        let norm = b.area().sqrt();
        let chord: Vec<f64> = shifted.iter().enumerate().map(|(i, &j)| (b.positions[i] - b.positions[j]).length() / norm).collect();
        println!("cat-02: one-ring-shifted map, mean edge length / sqrt(area) = {:.5}", summarize(&chord).mean);

        for max_sources in [Some(200), Some(1000), None] {
            let t = Instant::now();
            let v = nid(&a, &heat_a, &b, &heat_b, &GroundTruth::Identity, &NidOptions { max_sources, ..Default::default() }, &Progress::none())?;
            println!("cat-01 / cat-02 NID ({max_sources:?} sources, heat) = {:.2} x 1e-3 ({:.2} s)", v * 1e3, t.elapsed().as_secs_f64());
        }
    }

    let read_vts = |name: &str| std::fs::read_to_string(format!("{DATA}tosca5k/corres/{name}.vts")).ok();
    if let (Some(a), Some(b), Some(va), Some(vb)) =
        (load("tosca5k/wolf0.off"), load("tosca5k/wolf1.off"), read_vts("wolf0"), read_vts("wolf1"))
    {
        let gt = GroundTruth::from_vts(&va, &vb)?;
        let ha = HeatGeodesics::new(&a, &HeatOptions::default())?;
        let hb = HeatGeodesics::new(&b, &HeatOptions::default())?;
        let t = Instant::now();
        let v = nid(&a, &ha, &b, &hb, &gt, &NidOptions { max_sources: None, ..Default::default() }, &Progress::none())?;
        let GroundTruth::Pairs { src, .. } = &gt else { unreachable!() };
        println!(
            "TOSCA wolf0 / wolf1: {} / {} vertices, {} ground-truth pairs, NID (all pairs, heat) = {:.2} x 1e-3 ({:.2} s)",
            a.vertex_count(),
            b.vertex_count(),
            src.len(),
            v * 1e3,
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
