//! Accuracy laboratory: sphere-map and match options against the ground truth of real pairs.
//!
//! `cargo run --release --example accuracy_lab` with
//! - `PAIRS` (default `cat,lion`): comma-separated `animal` (pose 01 -> 05) or `animal-AA:animal-BB` of
//!   ../shared/data/sumner;
//! - `SPHERES`: JSON array of `SphereMapOptions` overrides (objects merged onto the defaults; default `[{}]`);
//! - `MATCHES`: JSON array of `MatchOptions` overrides (default `[{}]`).
//!
//! For each pair and sphere option it prints how well the two sphere maps agree (mean angle between
//! corresponding vertices after the least-squares rotation), and for each match option the NGE (mean, p95,
//! p99, border on the target grid), the candidates and the time of `match_prepared`.

use std::time::Instant;

use cubecorr::eval::{border_sources_on_target, GroundTruth, HeatGeodesics, HeatOptions, SEED_BORDER_MARGIN};
use cubecorr::evaluate::evaluate_forward_with;
use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::pipeline::{hks_channels_with, match_prepared, MatchOptions, PreparedShape};
use cubecorr::sphere::{sphere_map, SphereMapOptions};
use cubecorr::{Progress, TriMesh};
use serde_json::Value;

fn load(name: &str) -> TriMesh {
    let path = format!("{}/../shared/data/sumner/{name}.obj", env!("CARGO_MANIFEST_DIR"));
    read_mesh_file(std::path::Path::new(&path), &ReadOptions::default()).unwrap_or_else(|e| panic!("{path}: {e}")).mesh
}

fn merged<T: serde::de::DeserializeOwned + serde::Serialize + Default>(over: &Value) -> T {
    let mut base = serde_json::to_value(T::default()).unwrap();
    merge(&mut base, over);
    serde_json::from_value(base).unwrap_or_else(|e| panic!("options {over}: {e}"))
}

fn merge(base: &mut Value, over: &Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                merge(b.entry(k.clone()).or_insert(Value::Null), v);
            }
        }
        (b, o) => *b = o.clone(),
    }
}


fn env_list(name: &str) -> Vec<Value> {
    match std::env::var(name) {
        Ok(s) => serde_json::from_str::<Vec<Value>>(&s).unwrap_or_else(|e| panic!("{name}: {e}")),
        Err(_) => vec![Value::Object(Default::default())],
    }
}

fn main() {
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "cat,lion".into());
    let spheres = env_list("SPHERES");
    let matches = env_list("MATCHES");
    for pair in pairs.split(',') {
        let (a, b) = match pair.split_once(':') {
            Some((a, b)) => (a.to_string(), b.to_string()),
            None => (format!("{pair}-01"), format!("{pair}-05")),
        };
        let (src, tgt) = (load(&a), load(&b));
        println!("== {a} -> {b} ({} / {} vertices)", src.vertex_count(), tgt.vertex_count());
        let k = matches.iter().map(|m| merged::<MatchOptions>(m).hks_eigenpairs).max().unwrap_or(100);
        let hks_opts = HksOptions { k, ..HksOptions::default() };
        let hs = HksSolver::new(&src, &hks_opts, &Progress::none()).expect("hks");
        let ht = HksSolver::new(&tgt, &hks_opts, &Progress::none()).expect("hks");
        let geo = HeatGeodesics::new(&tgt, &HeatOptions::default()).expect("geodesics");
        for so in &spheres {
            let sopts: SphereMapOptions = merged(so);
            let t = Instant::now();
            let ss = sphere_map(&src, &sopts, &Progress::none()).expect("sphere");
            let st = sphere_map(&tgt, &sopts, &Progress::none()).expect("sphere");
            let ts = t.elapsed().as_secs_f64() / 2.0;
            let r = cubecorr::align::least_squares_rotation(&ss.positions, &st.positions);
            let ang: Vec<f64> = ss.positions.iter().zip(&st.positions).map(|(p, q)| (r * *p).angle_between(*q).to_degrees()).collect();
            let mean_ang = ang.iter().sum::<f64>() / ang.len() as f64;
            let mut sorted = ang.clone();
            sorted.sort_by(f64::total_cmp);
            println!(
                "sphere {so}: {ts:.2} s/mesh, distortion {:.3}/{:.3}, inverted {}/{}, agreement after ideal rotation mean {mean_ang:.2} deg, p90 {:.1} deg",
                ss.diagnostics.area_distortion_final,
                st.diagnostics.area_distortion_final,
                ss.diagnostics.inverted_final,
                st.diagnostics.inverted_final,
                sorted[sorted.len() * 9 / 10]
            );
            let border = border_sources_on_target(&st.positions, &GroundTruth::Identity, src.vertex_count(), SEED_BORDER_MARGIN).unwrap();
            for mo in &matches {
                let mopts: MatchOptions = merged(mo);
                let prep = |m: &TriMesh, s: &cubecorr::sphere::SphereMap, h: &HksSolver| PreparedShape {
                    mesh: m.clone(),
                    sphere: s.positions.clone(),
                    sphere_diagnostics: s.diagnostics.clone(),
                    channels: hks_channels_with(h, &mopts.hks_times, mopts.channels),
                    eigenpairs: h.eigenpairs().clone(),
                    seconds: (0.0, 0.0),
                };
                let (ps, pt) = (prep(&src, &ss, &hs), prep(&tgt, &st, &ht));
                let t = Instant::now();
                let res = match match_prepared(&ps, &pt, &mopts, &Progress::none()) {
                    Ok(r) => r,
                    Err(e) => {
                        println!("  match {mo}: error {e}");
                        continue;
                    }
                };
                let secs = t.elapsed().as_secs_f64();
                let e = evaluate_forward_with(&tgt, &geo, &res.forward, &border, &GroundTruth::Identity, &Progress::none()).expect("eval");
                let cands: Vec<String> = res
                    .report
                    .candidates
                    .iter()
                    .map(|c| format!("{:.3}/{:.3}{}", c.candidate.correlation, c.residual, if c.finished { "" } else { "*" }))
                    .collect();
                if let Ok(dir) = std::env::var("DUMP") {
                    let mut out = String::from("x,y,z,nge,border\n");
                    for (v, p) in src.positions.iter().enumerate() {
                        out += &format!("{},{},{},{},{}\n", p.x, p.y, p.z, e.per_vertex[v], border[v] as u8);
                    }
                    let _ = std::fs::create_dir_all(&dir);
                    let _ = std::fs::write(format!("{dir}/{a}-{b}.csv"), out);
                }
                println!(
                    "  match {mo}: mean {:.4} p95 {:.4} p99 {:.4} border {:.4} | {secs:.2} s | chosen {} of [{}] (corr/residual)",
                    e.all.mean,
                    e.all.p95,
                    e.all.p99,
                    e.border.mean,
                    res.report.chosen,
                    cands.join(", ")
                );
            }
        }
    }
}
