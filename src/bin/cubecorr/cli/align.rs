//! `cubecorr align SRC TGT [--json]`: sphere maps, HKS, and the rotation candidates.

use std::path::PathBuf;

use cubecorr::align::{axis_angle, rotation_candidates_multi, AlignOptions};
use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::mesh::validate;
use cubecorr::pipeline::hks_channels;
use cubecorr::sphere::{sphere_map, SphereMapOptions};
use cubecorr::{Progress, Result};

use super::common::{load, print_json, Stopwatch};

/// Arguments of `align`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Source mesh.
    source: PathBuf,
    /// Target mesh.
    target: PathBuf,
    /// Spherical-harmonic bandwidth.
    #[arg(long, default_value_t = 64)]
    bandwidth: usize,
    /// Number of the coarsest HKS times used.
    #[arg(long, default_value_t = 3)]
    channels: usize,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<i32> {
    let mut clock = Stopwatch::start();
    let mut stages: Vec<(String, f64)> = Vec::new();
    let src = load(&args.source)?.mesh;
    let tgt = load(&args.target)?.mesh;
    validate(&src)?;
    validate(&tgt)?;
    stages.push(("read".into(), clock.lap()));
    let so = SphereMapOptions::default();
    let ss = sphere_map(&src, &so, &Progress::none())?;
    let ts = sphere_map(&tgt, &so, &Progress::none())?;
    stages.push(("sphere maps".into(), clock.lap()));
    let ho = HksOptions::default();
    let sc = hks_channels(&HksSolver::new(&src, &ho, &Progress::none())?, &ho.times);
    let tc = hks_channels(&HksSolver::new(&tgt, &ho, &Progress::none())?, &ho.times);
    stages.push(("hks".into(), clock.lap()));
    let n = args.channels.clamp(1, sc.len());
    let s: Vec<&[f64]> = sc[..n].iter().map(|c| c.as_slice()).collect();
    let t: Vec<&[f64]> = tc[..n].iter().map(|c| c.as_slice()).collect();
    let ao = AlignOptions { bandwidth: args.bandwidth, ..AlignOptions::default() };
    let cands = rotation_candidates_multi(&ss.positions, &src.faces, &s, &ts.positions, &tgt.faces, &t, &ao, &Progress::none())?;
    stages.push(("alignment".into(), clock.lap()));
    if args.json {
        let list: Vec<_> = cands
            .iter()
            .map(|c| {
                let (axis, angle) = axis_angle(c.rotation);
                serde_json::json!({
                    "rotation": serde_json::to_value(c).ok().and_then(|v| v.get("rotation").cloned()),
                    "axis": [axis.x, axis.y, axis.z],
                    "angle_degrees": angle.to_degrees(),
                    "correlation": c.correlation,
                })
            })
            .collect();
        print_json(&serde_json::json!({ "candidates": list, "stage_seconds": stages }));
    } else {
        for (i, c) in cands.iter().enumerate() {
            let (axis, angle) = axis_angle(c.rotation);
            let r = c.rotation;
            println!(
                "candidate {i}: correlation {:.4}, angle {:.2} deg about [{:.4}, {:.4}, {:.4}]",
                c.correlation,
                angle.to_degrees(),
                axis.x,
                axis.y,
                axis.z
            );
            for row in 0..3 {
                println!("    [{:>9.5} {:>9.5} {:>9.5}]", r.col(0)[row], r.col(1)[row], r.col(2)[row]);
            }
        }
        for (s, t) in &stages {
            println!("time {s:<12} {t:.3} s");
        }
    }
    Ok(0)
}
