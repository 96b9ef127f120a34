//! Sphere-map benchmark: per-stage times and diagnostics on Sumner cat-01 and TOSCA-5k david0, then a
//! sweep over every closed mesh of ../shared/data (inverted triangles, area distortion, time).
//!
//! Run: `cargo bench --bench sphere_map` (native release). Skips what is absent. Set
//! `SPHERE_BENCH_QUICK=1` to stop after the two headline meshes.

use cubecorr::math::Vec3;
use cubecorr::sphere::{sphere_map, SphereMapOptions};
use cubecorr::{Progress, TriMesh};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Minimal OBJ / OFF reader (vertices and triangular faces only) so the bench does not depend on the
/// I/O module.
pub fn read_pub(path: &Path) -> Option<TriMesh> {
    read(path)
}

fn read(path: &Path) -> Option<TriMesh> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    if path.extension()? == "off" {
        let mut toks = text.split_whitespace().filter(|t| !t.is_empty());
        let head = toks.next()?;
        if head != "OFF" {
            return None;
        }
        let nv: usize = toks.next()?.parse().ok()?;
        let nf: usize = toks.next()?.parse().ok()?;
        toks.next()?;
        for _ in 0..nv {
            let p: Vec<f64> = (0..3).map(|_| toks.next().and_then(|t| t.parse().ok())).collect::<Option<_>>()?;
            pos.push(Vec3::new(p[0], p[1], p[2]));
        }
        for _ in 0..nf {
            let k: usize = toks.next()?.parse().ok()?;
            let idx: Vec<usize> = (0..k).map(|_| toks.next().and_then(|t| t.parse().ok())).collect::<Option<_>>()?;
            for j in 1..k - 1 {
                faces.push([idx[0], idx[j], idx[j + 1]]);
            }
        }
    } else {
        for line in text.lines() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => {
                    let p: Vec<f64> = it.take(3).map(|t| t.parse().unwrap_or(f64::NAN)).collect();
                    pos.push(Vec3::new(p[0], p[1], p[2]));
                }
                Some("f") => {
                    let idx: Vec<usize> =
                        it.map(|t| t.split('/').next().unwrap().parse::<usize>().unwrap() - 1).collect();
                    for j in 1..idx.len() - 1 {
                        faces.push([idx[0], idx[j], idx[j + 1]]);
                    }
                }
                _ => {}
            }
        }
    }
    Some(TriMesh::new(pos, faces))
}

fn data() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"))
}

fn run(name: &str, mesh: &TriMesh, opts: &SphereMapOptions, verbose: bool) -> Option<(usize, usize, f64, f64, f64)> {
    let t0 = Instant::now();
    let r = match sphere_map(mesh, opts, &Progress::none()) {
        Ok(r) => r,
        Err(e) => {
            println!("{name:<22} ERROR {e}");
            return None;
        }
    };
    let secs = t0.elapsed().as_secs_f64();
    let d = &r.diagnostics;
    if verbose {
        println!("{name}: {} vertices, {} faces, total {:.3} s", mesh.vertex_count(), mesh.face_count(), secs);
        for (s, t) in &d.stage_seconds {
            println!("  {s:<10} {t:.3} s");
        }
        println!("  {}", serde_json::to_string(d).unwrap());
    }
    Some((d.inverted_after_cmcf, d.inverted_final, d.area_distortion_cmcf, d.area_distortion_final, secs))
}

fn main() {
    let opts = SphereMapOptions::default();
    let root = data();
    let headline = [root.join("sumner/cat-01.obj"), root.join("tosca5k/david0.off")];
    for p in &headline {
        match read(p) {
            Some(m) => {
                run(p.file_name().unwrap().to_str().unwrap(), &m, &opts, true);
            }
            None => println!("skipping {} (absent)", p.display()),
        }
    }
    if std::env::var("SPHERE_BENCH_QUICK").is_ok() {
        return;
    }
    let mut files: Vec<PathBuf> = Vec::new();
    for dir in ["sumner", "tosca5k"] {
        if let Ok(rd) = std::fs::read_dir(root.join(dir)) {
            for e in rd.flatten() {
                let p = e.path();
                let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
                let stem = p.file_stem().and_then(|e| e.to_str()).unwrap_or("");
                if (ext == "obj" || ext == "off") && stem != "victoria10" {
                    files.push(p);
                }
            }
        }
    }
    files.sort();
    println!("\n{:<22} {:>8} {:>8} {:>9} {:>9} {:>7}", "mesh", "inv_cmcf", "inv_fin", "dist_cmcf", "dist_fin", "secs");
    let (mut worst_inv, mut worst_dist, mut total_t, mut count) = (0usize, 0.0f64, 0.0, 0usize);
    for p in &files {
        let Some(m) = read(p) else { continue };
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        if let Some((ic, inv, dc, df, s)) = run(&name, &m, &opts, false) {
            println!("{name:<22} {ic:>8} {inv:>8} {dc:>9.3} {df:>9.3} {s:>7.3}");
            worst_inv = worst_inv.max(inv);
            worst_dist = worst_dist.max(df);
            total_t += s;
            count += 1;
        }
    }
    if count > 0 {
        println!(
            "\n{count} meshes: max inverted after authalic {worst_inv}, max distortion {worst_dist:.3}, mean time {:.3} s",
            total_t / count as f64
        );
    }
}
