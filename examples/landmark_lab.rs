//! Landmark laboratory (Sumner pairs, identity ground truth): the extremities of both shapes, the pairs
//! the pipeline's coarse registration would make, and how pose-invariant the geodesic-distance channels of
//! the true pairs are. `cargo run --release --example landmark_lab` with env `PAIRS=cat-01:cat-05,...`.

use cubecorr::candidate_selection::{signal_extremities, EXTREMITY_RADIUS};
use cubecorr::landmarks::geodesic_channels;
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::pipeline::{prepare, MatchOptions};
use cubecorr::{Progress, TriMesh};

fn load(name: &str) -> TriMesh {
    let path = format!("{}/../shared/data/sumner/{name}.obj", env!("CARGO_MANIFEST_DIR"));
    read_mesh_file(std::path::Path::new(&path), &ReadOptions::default()).unwrap_or_else(|e| panic!("{path}: {e}")).mesh
}

/// Flat 1-to-4 midpoint subdivision (the surface is unchanged; original vertices keep their indices).
fn subdivide(m: &TriMesh) -> TriMesh {
    let mut pos = m.positions.clone();
    let mut mid = std::collections::HashMap::new();
    let mut faces = Vec::with_capacity(m.faces.len() * 4);
    let mut get = |a: usize, b: usize, pos: &mut Vec<cubecorr::math::Vec3>| {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            pos.push((pos[a] + pos[b]) * 0.5);
            pos.len() - 1
        })
    };
    for f in &m.faces {
        let ab = get(f[0], f[1], &mut pos);
        let bc = get(f[1], f[2], &mut pos);
        let ca = get(f[2], f[0], &mut pos);
        faces.extend([[f[0], ab, ca], [ab, f[1], bc], [ca, bc, f[2]], [ab, bc, ca]]);
    }
    TriMesh { positions: pos, faces }
}

fn main() {
    if let Ok(name) = std::env::var("GEODESIC_CHECK") {
        let m = load(&name);
        let fine = subdivide(&subdivide(&m));
        let n = m.vertex_count();
        let sa = m.area().sqrt();
        let heat = cubecorr::eval::HeatGeodesics::new(&m, &cubecorr::eval::HeatOptions::default()).unwrap();
        for src in [0usize, n / 3, 2 * n / 3] {
            let exact = cubecorr::eval::fast_marching_distances(&fine, &[src]).unwrap();
            let rows = [
                ("heat", heat.distances_from(&[src]).unwrap()),
                ("fast marching", cubecorr::eval::fast_marching_distances(&m, &[src]).unwrap()),
                ("dijkstra", cubecorr::eval::dijkstra_distances(&m, &[src]).unwrap()),
            ];
            for (label, d) in rows {
                let mut err: Vec<f64> = (0..n).map(|i| (d[i] - exact[i]) / sa).collect();
                let mean = err.iter().sum::<f64>() / n as f64;
                let mabs = err.iter().map(|x| x.abs()).sum::<f64>() / n as f64;
                err.sort_by(|a, b| a.total_cmp(b));
                let rel = (0..n).filter(|&i| exact[i] > 0.0).map(|i| ((d[i] - exact[i]) / exact[i]).abs()).sum::<f64>() / n as f64;
                println!("{name} source {src}: {label:14} mean signed {mean:+.4} mean abs {mabs:.4} min {:+.4} max {:+.4} (sqrt-area units), mean rel {rel:.4}", err[0], err[n - 1]);
            }
        }
        return;
    }
    let pairs = std::env::var("PAIRS").unwrap_or_else(|_| "cat-01:cat-05".into());
    let radius: f64 = std::env::var("EXT_R").ok().and_then(|s| s.parse().ok()).unwrap_or(EXTREMITY_RADIUS);
    let opts = MatchOptions::default();
    for pair in pairs.split(',') {
        let (a, b) = pair.split_once(':').expect("a:b");
        let (ma, mb) = (load(a), load(b));
        let pa = prepare(&ma, &opts, &Progress::none()).unwrap();
        let pb = prepare(&mb, &opts, &Progress::none()).unwrap();
        let ext = |p: &cubecorr::pipeline::PreparedShape| {
            signal_extremities(&p.mesh, p.channels.last().unwrap(), radius * p.mesh.area().sqrt())
        };
        let (ea, eb) = (ext(&pa), ext(&pb));
        println!("{pair}: extremities {a} {ea:?}, {b} {eb:?}; areas {:.4} {:.4}", ma.area(), mb.area());
        // pose invariance of the registration channels (identity truth): mean squared difference over the
        // variance of both together, per HKS time
        for (k, (ca, cb)) in pa.channels.iter().zip(&pb.channels).enumerate() {
            let all: Vec<f64> = ca.iter().chain(cb).copied().collect();
            let mean = all.iter().sum::<f64>() / all.len() as f64;
            let var = all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / all.len() as f64;
            let r = ca.iter().zip(cb).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / ca.len() as f64 / var;
            println!("  channel {k} (t = {}): ground-truth residual / variance {r:.4}", opts.hks_times[k]);
        }
        // pose invariance of the distance channels from source extremities (identity truth)
        let da = geodesic_channels(&ma, &ea).unwrap();
        let db = geodesic_channels(&mb, &ea).unwrap();
        for (k, &e) in ea.iter().enumerate() {
            let n = da[k].len() as f64;
            let mean = da[k].iter().sum::<f64>() / n;
            let var = da[k].iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
            let diff = da[k].iter().zip(&db[k]).map(|(x, y)| (x - y).abs()).sum::<f64>() / n;
            let rel = da[k].iter().zip(&db[k]).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n / var;
            // nearest target extremity to the true image of e
            let sb = mb.area().sqrt();
            let near = eb.iter().map(|&f| ((mb.positions[f] - mb.positions[e]).length() / sb, f)).min_by(|x, y| x.0.total_cmp(&y.0));
            let fa = cubecorr::eval::fast_marching_distances(&ma, &[e]).unwrap();
            let fb = cubecorr::eval::fast_marching_distances(&mb, &[e]).unwrap();
            let (sa, sb2) = (ma.area().sqrt(), mb.area().sqrt());
            let fm_heat = fa.iter().zip(&da[k]).map(|(x, y)| (x / sa - y).abs()).sum::<f64>() / n;
            let fm_pose = fa.iter().zip(&fb).map(|(x, y)| (x / sa - y / sb2).abs()).sum::<f64>() / n;
            let ga = cubecorr::eval::dijkstra_distances(&ma, &[e]).unwrap();
            let dj = |v: &[f64]| v.iter().zip(&ga).map(|(x, y)| (x - y).abs()).sum::<f64>() / n / sa;
            let hs: Vec<f64> = da[k].iter().map(|x| x * sa).collect();
            println!("  dijkstra vs fm {:.4}, vs heat {:.4}; max dijkstra {:.4} fm {:.4} heat {:.4}", dj(&fa), dj(&hs), ga.iter().cloned().fold(f64::NAN, f64::max)/sa, fa.iter().cloned().fold(f64::NAN, f64::max)/sa, da[k].iter().cloned().fold(f64::NAN, f64::max));
            println!("  fast marching: |fm_a - heat_a| {fm_heat:.4}, |fm_a - fm_b| {fm_pose:.4}; areas {:.4} {:.4}", ma.area(), mb.area());
            println!("  landmark {e}: mean |d_a - d_b| {diff:.4} (sqrt-area units), residual/variance {rel:.4}, std {:.3}; nearest target extremity {near:?}", var.sqrt());
        }
    }
}
