//! End-to-end pipeline benchmark and registration diagnostics (`docs/registration.md`).
//!
//! - `cargo bench --bench pipeline` : stage timings of `pipeline::run` on Sumner cat-01 -> cat-05 (native
//!   release), then mean / p95 / p99 NGE (heat-method geodesics, identity ground truth) of cat-01 -> cat-05,
//!   lion-01 -> lion-05 and the built-in sample pair. Sumner pairs are skipped with a message when the data
//!   is absent.
//! - `cargo bench --bench pipeline -- diag [PAIR...]` : per pair, the ideal rotation (least squares on
//!   corresponding sphere-map vertices) against the alignment candidates, NGE after rotation only and after
//!   each flow level for every candidate and for the ideal rotation.
//! - `cargo bench --bench pipeline -- sweep JSON [JSON...]` : `match_prepared` with each `MatchOptions` JSON on
//!   the pairs (`PAIRS=cat,lion,sample` selects), NGE and time.
//!
//! Prepared shapes (sphere map + eigenpairs) are cached under `$TMPDIR/cubecorr-bench-cache` for `diag` and
//! `sweep` (delete the folder after changing the sphere map or the eigensolver).

use std::path::{Path, PathBuf};
use std::time::Instant;

use cubecorr::align::{self, AlignOptions};
use cubecorr::eval::{border_sources_on_target, ErrorSummary, GroundTruth, HeatGeodesics, HeatOptions};
use cubecorr::evaluate::evaluate_forward_with;
use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::math::{Mat3, Vec3};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::nearest_point::{MeshLocator, SurfacePoint};
use cubecorr::operators::eigen::EigenPairs;
use cubecorr::optical_flow::Registrar;
use cubecorr::pipeline::{hks_channels_with, match_prepared, prepare, run, MatchOptions, PreparedShape};
use cubecorr::{Progress, TriMesh};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner/");

fn load_pair(name: &str) -> Option<(TriMesh, TriMesh)> {
    match name {
        "sample" => Some(cubecorr::mesh::generate::sample_pair()),
        _ => {
            // `cat` / `lion`: poses 01 -> 05; `cat-05:cat-07`: any two Sumner meshes
            let (a, b) = match name.split_once(':') {
                Some((x, y)) => (PathBuf::from(format!("{DATA}{x}.obj")), PathBuf::from(format!("{DATA}{y}.obj"))),
                None => (PathBuf::from(format!("{DATA}{name}-01.obj")), PathBuf::from(format!("{DATA}{name}-05.obj"))),
            };
            if !a.exists() || !b.exists() {
                println!("skipping {name}: {} not found", a.display());
                return None;
            }
            let ro = ReadOptions::default();
            Some((read_mesh_file(&a, &ro).ok()?.mesh, read_mesh_file(&b, &ro).ok()?.mesh))
        }
    }
}

fn cache_dir() -> PathBuf {
    std::env::temp_dir().join("cubecorr-bench-cache")
}

fn write_f64s(out: &mut Vec<u8>, v: &[f64]) {
    out.extend_from_slice(&(v.len() as u64).to_le_bytes());
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn read_f64s(b: &[u8], at: &mut usize) -> Option<Vec<f64>> {
    let n = u64::from_le_bytes(b.get(*at..*at + 8)?.try_into().ok()?) as usize;
    *at += 8;
    let mut v = Vec::with_capacity(n);
    for _ in 0..n {
        v.push(f64::from_le_bytes(b.get(*at..*at + 8)?.try_into().ok()?));
        *at += 8;
    }
    Some(v)
}

/// Sphere map and eigenpairs of `mesh`, cached under `key`.
fn prepared_cached(key: &str, mesh: &TriMesh, options: &MatchOptions) -> (Vec<Vec3>, HksSolver, f64) {
    let path = cache_dir().join(format!("{key}-{}-{}.bin", mesh.vertex_count(), options.hks_eigenpairs));
    if let Ok(b) = std::fs::read(&path) {
        let mut at = 0;
        if let (Some(s), Some(vals), Some(vecs)) = (read_f64s(&b, &mut at), read_f64s(&b, &mut at), read_f64s(&b, &mut at)) {
            let sphere = s.chunks(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
            let k = vals.len();
            let pairs = EigenPairs {
                values: vals,
                vectors: vecs,
                n: mesh.vertex_count(),
                residuals: vec![0.0; k],
                shift: 0.0,
                restarts: 0,
                operator_applications: 0,
                krylov_dim: 0,
                deflation_rounds: 0,
            };
            return (sphere, HksSolver::from_eigenpairs(pairs), 0.0);
        }
    }
    let t = Instant::now();
    let sphere = cubecorr::sphere::sphere_map(mesh, &Default::default(), &Progress::none()).expect("sphere map").positions;
    let hks = HksSolver::new(mesh, &HksOptions { k: options.hks_eigenpairs, ..HksOptions::default() }, &Progress::none()).expect("hks");
    let secs = t.elapsed().as_secs_f64();
    let mut out = Vec::new();
    write_f64s(&mut out, &sphere.iter().flat_map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>());
    write_f64s(&mut out, &hks.eigenpairs().values);
    write_f64s(&mut out, &hks.eigenpairs().vectors);
    let _ = std::fs::create_dir_all(cache_dir());
    let _ = std::fs::write(&path, out);
    (sphere, hks, secs)
}

fn prepared(key: &str, mesh: &TriMesh, options: &MatchOptions) -> PreparedShape {
    let (sphere, hks, secs) = prepared_cached(key, mesh, options);
    PreparedShape {
        mesh: mesh.clone(),
        sphere,
        sphere_diagnostics: Default::default(),
        channels: hks_channels_with(&hks, &options.hks_times, options.channels),
        eigenpairs: hks.eigenpairs().clone(),
        seconds: (secs, 0.0),
    }
}


struct Nge {
    all: ErrorSummary,
    border: ErrorSummary,
    hit: f64,
}

struct Evaluator {
    target: TriMesh,
    geo: HeatGeodesics,
    truth: GroundTruth,
}

impl Evaluator {
    fn new(target: &TriMesh) -> Self {
        Evaluator { target: target.clone(), geo: HeatGeodesics::new(target, &HeatOptions::default()).expect("heat"), truth: GroundTruth::Identity }
    }

    fn forward(&self, src_pos: &[Vec3], tgt_pos: &[Vec3]) -> (Vec<SurfacePoint>, Vec<usize>) {
        let loc = MeshLocator::new(tgt_pos, &self.target.faces);
        src_pos.iter().map(|p| (loc.nearest_point(*p), loc.nearest_vertex(*p))).unzip()
    }

    fn nge(&self, src_pos: &[Vec3], tgt_pos: &[Vec3], target_sphere: &[Vec3]) -> Nge {
        let (fwd, fv) = self.forward(src_pos, tgt_pos);
        self.nge_of(&fwd, &fv, target_sphere)
    }

    fn nge_full(&self, src_pos: &[Vec3], tgt_pos: &[Vec3], border_from: &[Vec3]) -> Vec<f64> {
        let (fwd, _) = self.forward(src_pos, tgt_pos);
        let flags = vec![false; fwd.len()];
        let _ = border_from;
        evaluate_forward_with(&self.target, &self.geo, &fwd, &flags, &self.truth, &Progress::none()).expect("eval").per_vertex
    }

    /// `target_sphere`: the target sphere map in the grid's frame (border vertices are taken on it).
    fn nge_of(&self, fwd: &[SurfacePoint], fv: &[usize], target_sphere: &[Vec3]) -> Nge {
        let flags = border_sources_on_target(target_sphere, &self.truth, fwd.len(), 0.1).expect("border flags");
        let e = evaluate_forward_with(&self.target, &self.geo, fwd, &flags, &self.truth, &Progress::none()).expect("eval");
        let mut hit = vec![false; self.target.vertex_count()];
        fv.iter().for_each(|&t| hit[t] = true);
        Nge { all: e.all, border: e.border, hit: hit.iter().filter(|h| **h).count() as f64 / hit.len() as f64 }
    }
}

fn line(label: &str, n: &Nge) -> String {
    format!(
        "{label:<34} mean {:.4} p95 {:.4} p99 {:.4} max {:.3} | border mean {:.4} | hit {:.1}%",
        n.all.mean,
        n.all.p95,
        n.all.p99,
        n.all.max,
        n.border.mean,
        100.0 * n.hit
    )
}

fn rotate(p: &[Vec3], r: Mat3) -> Vec<Vec3> {
    p.iter().map(|x| (r * *x).normalize()).collect()
}

fn diag(pair: &str, options: &MatchOptions) {
    let Some((a, b)) = load_pair(pair) else { return };
    println!("== {pair}: {} / {} vertices", a.vertex_count(), b.vertex_count());
    let src = prepared(&format!("{pair}-a"), &a, options);
    let tgt = prepared(&format!("{pair}-b"), &b, options);
    let ev = Evaluator::new(&b);
    let ideal = cubecorr::align::least_squares_rotation(&src.sphere, &tgt.sphere);
    let resid_ideal: f64 =
        src.sphere.iter().zip(&tgt.sphere).map(|(p, q)| (ideal * *p).angle_between(*q).to_degrees()).sum::<f64>() / a.vertex_count() as f64;
    println!("ideal rotation: angle {:.2} deg, mean angular residual of corresponding vertices {:.2} deg", align::axis_angle(ideal).1.to_degrees(), resid_ideal);
    let na = options.align_channels.min(src.channels.len());
    let sa: Vec<&[f64]> = src.channels[..na].iter().map(|c| c.as_slice()).collect();
    let ta: Vec<&[f64]> = tgt.channels[..na].iter().map(|c| c.as_slice()).collect();
    let t = Instant::now();
    let ao = AlignOptions { bandwidth: options.bandwidth, max_candidates: options.max_candidates, ..AlignOptions::default() };
    let cands = align::rotation_candidates_multi(&src.sphere, &a.faces, &sa, &tgt.sphere, &b.faces, &ta, &ao, &Progress::none()).expect("align");
    println!("alignment {:.2} s, {} candidates", t.elapsed().as_secs_f64(), cands.len());
    // residual at the ground truth: normalised channels compared vertex to vertex
    let mut gt_res = Vec::new();
    for (cs, ct) in src.channels.iter().zip(&tgt.channels) {
        let all: Vec<f64> = cs.iter().chain(ct).copied().collect();
        let m = all.iter().sum::<f64>() / all.len() as f64;
        let sd = (all.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / all.len() as f64).sqrt();
        gt_res.push(cs.iter().zip(ct).map(|(a, b)| ((a - b) / sd).powi(2)).sum::<f64>() / cs.len() as f64);
    }
    println!("ground-truth residual per channel {:.4?} mean {:.4}", gt_res, gt_res.iter().sum::<f64>() / gt_res.len() as f64);
    if std::env::var("TRUTH").is_ok() && a.vertex_count() == b.vertex_count() {
        let mut rg = Registrar::new(&tgt.sphere, &a.faces, &src.channels, &tgt.sphere, &b.faces, &tgt.channels, &options.registration_options()).expect("registrar");
        println!("   truth start: residual {:.4} sym {:.4}", rg.residual(), rg.symmetric_residual());
        for li in 0..rg.level_count() {
            let res = rg.run_level(&Progress::none()).expect("level");
            let n = ev.nge(rg.src_positions(), rg.tgt_positions(), &tgt.sphere);
            println!("{}  res {:.4}", line(&format!("   truth after level {li}"), &n), res);
        }
    }
    let mut starts: Vec<(String, Mat3)> = vec![("ideal".into(), ideal)];
    for (i, c) in cands.iter().enumerate() {
        let off = align::rotation_angle_between(c.rotation, ideal).to_degrees();
        println!("candidate {i}: corr {:.4}, angle {:.2} deg, {:.2} deg from ideal", c.correlation, align::axis_angle(c.rotation).1.to_degrees(), off);
        starts.push((format!("cand{i}"), c.rotation));
    }
    let reg = options.registration_options();
    let only: Option<usize> = std::env::var("ONLY").ok().and_then(|s| s.parse().ok());
    for (si, (name, r)) in starts.iter().enumerate() {
        if only.is_some_and(|o| o != si) {
            continue;
        }
        let rotated = rotate(&src.sphere, *r);
        let n0 = ev.nge(&rotated, &tgt.sphere, &tgt.sphere);
        println!("{}", line(&format!("{name} rotation only"), &n0));
        let mut rg = Registrar::new(&rotated, &a.faces, &src.channels, &tgt.sphere, &b.faces, &tgt.channels, &reg).expect("registrar");
        println!("   initial residual {:.4} sym {:.4}", rg.residual(), rg.symmetric_residual());
        for li in 0..rg.level_count() {
            let t = Instant::now();
            let res = rg.run_level(&Progress::none()).expect("level");
            let secs = t.elapsed().as_secs_f64();
            let n = ev.nge(rg.src_positions(), rg.tgt_positions(), &tgt.sphere);
            let inv = (
                cubecorr::sphere::count_inverted(rg.src_positions(), &a.faces),
                cubecorr::sphere::count_inverted(rg.tgt_positions(), &b.faces),
            );
            println!(
                "{}  res {:.4} sym {:.4} inv {:?} {:.1}s",
                line(&format!("   {name} after level {}", reg.levels[li]), &n),
                res,
                rg.symmetric_residual(),
                inv,
                secs
            );
        }
        if a.vertex_count() == b.vertex_count() {
            // error against the displacement the flow had to find (angle between rotated source vertex and
            // its true target vertex)
            let n1 = ev.nge_full(rg.src_positions(), rg.tgt_positions(), &rotated);
            let need: Vec<f64> = rotated.iter().zip(&tgt.sphere).map(|(p, q)| p.angle_between(*q).to_degrees()).collect();
            let edges = [0.0, 5.0, 10.0, 20.0, 30.0, 45.0, 180.0];
            for w in edges.windows(2) {
                let idx: Vec<usize> = (0..need.len()).filter(|&i| need[i] >= w[0] && need[i] < w[1]).collect();
                let m = |e: &[f64]| idx.iter().map(|&i| e[i]).sum::<f64>() / idx.len().max(1) as f64;
                println!("     needed {:>3}-{:<3} deg: {:>5} vertices, NGE after: mean {:.4}", w[0], w[1], idx.len(), m(&n1));
            }
            let hist = [0.0, 0.025, 0.05, 0.1, 0.15, 0.2, 0.3, 10.0];
            let h: Vec<usize> = hist.windows(2).map(|w| n1.iter().filter(|&&e| e >= w[0] && e < w[1]).count()).collect();
            println!("     NGE histogram {:?} over bins {:?}", h, hist);
        }
    }
}

fn sweep(jsons: &[String]) {
    let pairs: Vec<String> = std::env::var("PAIRS").unwrap_or_else(|_| "cat,lion,sample".into()).split(',').map(String::from).collect();
    for pair in &pairs {
        let Some((a, b)) = load_pair(pair) else { continue };
        let ev = Evaluator::new(&b);
        let base = MatchOptions::default();
        let src = prepared(&format!("{pair}-a"), &a, &base);
        let tgt = prepared(&format!("{pair}-b"), &b, &base);
        for js in jsons {
            let o = match MatchOptions::from_json(js) {
                Ok(o) => o,
                Err(e) => {
                    println!("bad options {js}: {e}");
                    continue;
                }
            };
            let (src, tgt) = if o.hks_times != base.hks_times || o.hks_eigenpairs != base.hks_eigenpairs || o.channels != base.channels {
                (prepared(&format!("{pair}-a"), &a, &o), prepared(&format!("{pair}-b"), &b, &o))
            } else {
                (src.clone(), tgt.clone())
            };
            let t = Instant::now();
            let r = match_prepared(&src, &tgt, &o, &Progress::none()).expect("match");
            let secs = t.elapsed().as_secs_f64();
            let n = ev.nge_of(&r.forward, &r.forward_vertices, &r.target_sphere_initial);
            println!(
                "{}  chosen {} of {}  {:.1}s",
                line(&format!("{pair} {js}"), &n),
                r.report.chosen,
                r.report.candidates.len(),
                secs
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    match args.first().map(String::as_str) {
        Some("diag") => {
            let o = MatchOptions::from_json(&std::env::var("OPTIONS").unwrap_or_default()).expect("OPTIONS");
            let pairs: Vec<&str> = if args.len() > 1 { args[1..].iter().map(String::as_str).collect() } else { vec!["cat", "lion", "sample"] };
            for p in pairs {
                diag(p, &o);
            }
        }
        Some("sweep") => sweep(&args[1..]),
        _ => end_to_end(),
    }
}

fn end_to_end() {
    let o = MatchOptions::default();
    println!("pipeline benchmark (native release, default options)");
    for pair in ["cat", "lion", "sample"] {
        let Some((a, b)) = load_pair(pair) else { continue };
        let t = Instant::now();
        let r = run(&a, &b, &o, &Progress::none()).expect("run");
        let total = t.elapsed().as_secs_f64();
        println!("== {pair}-01 -> {pair}-05: {} / {} vertices, total {total:.2} s", a.vertex_count(), b.vertex_count());
        for (stage, s) in &r.report.stage_seconds {
            println!("   {stage:<28} {s:>7.3} s");
        }
        let ev = Evaluator::new(&b);
        let n = ev.nge_of(&r.forward, &r.forward_vertices, &r.target_sphere_initial);
        println!("{}", line(&format!("   NGE {pair}"), &n));
        for (i, c) in r.report.candidates.iter().enumerate() {
            println!("   candidate {i}: corr {:.4} angle {:.1} residual {:.4}{}", c.candidate.correlation, c.angle_degrees, c.residual, if i == r.report.chosen { " <- chosen" } else { "" });
        }
    }
    let _ = prepare; // (kept in scope for the sweep helpers)
    let _ = Path::new("");
}
