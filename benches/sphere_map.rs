//! Sphere-map benchmark: per-stage times and diagnostics on Sumner cat-01 and TOSCA-5k david0, then a
//! sweep over every closed mesh of ../shared/data (inverted triangles, area distortion, time).
//!
//! Run: `cargo bench --bench sphere_map` (native release). Skips what is absent. Set
//! `SPHERE_BENCH_QUICK=1` to stop after the two headline meshes.

use cubecorr::sphere::{sphere_map, SphereMapOptions};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::{Progress, TriMesh};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn read(path: &Path) -> Option<TriMesh> {
    read_mesh_file(path, &ReadOptions::default()).ok().map(|l| l.mesh)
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

/// Default options, overridden by the JSON object in `SPHERE_OPTS` (merged one level deep, e.g.
/// `{"authalic_options":{"memory":0}}`).
fn options() -> SphereMapOptions {
    let mut v = serde_json::to_value(SphereMapOptions::default()).unwrap();
    if let Ok(text) = std::env::var("SPHERE_OPTS") {
        let over: serde_json::Value = serde_json::from_str(&text).expect("SPHERE_OPTS is JSON");
        for (k, x) in over.as_object().expect("object") {
            match (v.get_mut(k), x) {
                (Some(serde_json::Value::Object(dst)), serde_json::Value::Object(src)) => {
                    for (k2, x2) in src {
                        dst.insert(k2.clone(), x2.clone());
                    }
                }
                _ => {
                    v[k] = x.clone();
                }
            }
        }
        println!("options: {v}");
    }
    serde_json::from_value(v).expect("valid options")
}

fn main() {
    let opts = options();
    let root = data();
    let headline = [root.join("sumner/cat-01.obj"), root.join("tosca5k/david0.off")];
    for p in headline.iter().filter(|_| std::env::var("SPHERE_BENCH_SKIP_HEAD").is_err()) {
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
    if let Ok(filter) = std::env::var("SPHERE_BENCH_FILTER") {
        let keys: Vec<&str> = filter.split(',').collect();
        files.retain(|p| keys.iter().any(|k| p.to_string_lossy().contains(k)));
    }
    println!("\n{:<22} {:>8} {:>8} {:>9} {:>9} {:>7}", "mesh", "inv_cmcf", "inv_fin", "dist_cmcf", "dist_fin", "secs");
    let (mut worst_inv, mut worst_dist, mut total_t, mut count) = (0usize, 0.0f64, 0.0, 0usize);
    for p in &files {
        let Some(m) = read(p) else { continue };
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        if let Some((ic, inv, dc, df, s)) = run(&name, &m, &opts, std::env::var("SPHERE_BENCH_VERBOSE").is_ok()) {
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
