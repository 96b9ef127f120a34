//! Signal laboratory for a misplaced region: can the registration's signals tell a wrong map from the
//! ground truth there?
//!
//! `cargo run --release --example head_lab` with `SRC` and `TGT` (mesh files), `DIR` (a `cubecorr match`
//! output, its `forward_vertices.txt` the map looked at) and `NGE` (a `cubecorr eval --gt` `nge.csv`: the
//! ground-truth target vertex of each source vertex that has one, and its error). `BAD` (default 0.1): the
//! NGE over which a source vertex belongs to the region. Optional `MATCH` (JSON `MatchOptions`, for the HKS
//! times and eigenpairs).
//!
//! For each registration channel (the pipeline's HKS channels, each standardised over both shapes
//! together, as the registration does) and for the smoothed mean curvature (standardised likewise), over
//! the region and over the other vertices with a ground truth: the mean squared difference between the
//! source vertex's value and the target's value at the mapped vertex and at the ground-truth vertex, and
//! the Pearson correlation of the source's values with each. A signal that fits the truth clearly better
//! than the map in the region could pull the map there; one that fits both alike cannot.

use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::operators::{smoothed_mean_curvature, CURVATURE_SMOOTHING};
use cubecorr::pipeline::{prepare, MatchOptions};
use cubecorr::{Progress, TriMesh};

fn load(path: &str) -> TriMesh {
    read_mesh_file(std::path::Path::new(path), &ReadOptions::default()).unwrap_or_else(|e| panic!("{path}: {e}")).mesh
}

fn var(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("set {name}"))
}

/// Both signals standardised by their joint mean and standard deviation.
fn standardised(s: &[f64], t: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (mean, variance) = cubecorr::math::joint_mean_variance(s, t);
    let sd = variance.sqrt().max(f64::MIN_POSITIVE);
    (s.iter().map(|x| (x - mean) / sd).collect(), t.iter().map(|x| (x - mean) / sd).collect())
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    ab / (aa * bb).sqrt().max(f64::MIN_POSITIVE)
}

fn main() {
    let (src, tgt) = (load(&var("SRC")), load(&var("TGT")));
    let options = match std::env::var("MATCH") {
        Ok(json) => MatchOptions::from_json(&json).expect("MATCH"),
        Err(_) => MatchOptions::default(),
    };
    let bad: f64 = std::env::var("BAD").map(|s| s.parse().expect("BAD")).unwrap_or(0.1);
    let mapped: Vec<usize> = std::fs::read_to_string(format!("{}/forward_vertices.txt", var("DIR")))
        .expect("forward_vertices.txt")
        .lines()
        .map(|l| l.trim().parse().expect("a vertex index"))
        .collect();
    // (source vertex, truth vertex, nge)
    let rows: Vec<(usize, usize, f64)> = std::fs::read_to_string(var("NGE"))
        .expect("nge.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect();
    let ps = prepare(&src, &options, &Progress::none()).expect("prepare source");
    let pt = prepare(&tgt, &options, &Progress::none()).expect("prepare target");
    let mut signals: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for (c, (hs, ht)) in ps.channels.iter().zip(&pt.channels).enumerate() {
        let (s, t) = standardised(hs, ht);
        signals.push((format!("hks{c}"), s, t));
    }
    let (cs, ct) = (smoothed_mean_curvature(&src, CURVATURE_SMOOTHING).unwrap(), smoothed_mean_curvature(&tgt, CURVATURE_SMOOTHING).unwrap());
    let (s, t) = standardised(&cs, &ct);
    signals.push(("curv".into(), s, t));
    let (region, rest): (Vec<&(usize, usize, f64)>, Vec<_>) = rows.iter().partition(|r| r.2 > bad);
    println!("region: {} source vertices with NGE > {bad} (mean {:.4}); rest {}", region.len(), region.iter().map(|r| r.2).sum::<f64>() / region.len().max(1) as f64, rest.len());
    println!("{:>6} | {:>28} | {:>28}", "signal", "region: msd map/truth, r map/truth", "rest: msd map/truth, r map/truth");
    for (name, s, t) in &signals {
        let figures = |set: &[&(usize, usize, f64)]| {
            let (mut dm, mut dt) = (0.0, 0.0);
            let (mut a, mut bm, mut bt) = (Vec::new(), Vec::new(), Vec::new());
            for &&(i, g, _) in set {
                let m = mapped[i];
                dm += (s[i] - t[m]).powi(2);
                dt += (s[i] - t[g]).powi(2);
                a.push(s[i]);
                bm.push(t[m]);
                bt.push(t[g]);
            }
            let n = set.len().max(1) as f64;
            format!("{:.3} / {:.3}, {:.3} / {:.3}", dm / n, dt / n, pearson(&a, &bm), pearson(&a, &bt))
        };
        println!("{name:>6} | {:>28} | {:>28}", figures(&region), figures(&rest));
    }
}
