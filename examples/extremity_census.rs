//! Extremity census: how many extremities (`candidate_selection::signal_extremities` on the finest HKS
//! channel, at the pipeline's radius) every development shape has. `cargo run --release --example
//! extremity_census` with optional `SHAPES` (comma-separated names as in candidate_lab; default every Sumner
//! pose and every TOSCA-5k shape).

use cubecorr::candidate_selection::{signal_extremities, EXTREMITY_RADIUS};
use cubecorr::pipeline::{prepare, MatchOptions};
use cubecorr::Progress;

#[allow(dead_code)] // the census reads no ground truth
mod common;
use common::{data, load};

fn main() {
    let shapes: Vec<String> = match std::env::var("SHAPES") {
        Ok(s) => s.split(',').map(String::from).collect(),
        Err(_) => {
            let mut names = Vec::new();
            for dir in ["sumner", "tosca5k"] {
                let mut v: Vec<String> = std::fs::read_dir(data(dir))
                    .unwrap()
                    .filter_map(|e| e.ok()?.file_name().into_string().ok())
                    .filter(|f| (f.ends_with(".obj") || f.ends_with(".off")) && !f.contains("reference"))
                    .map(|f| f[..f.len() - 4].to_string())
                    .collect();
                v.sort();
                names.extend(v);
            }
            names
        }
    };
    let opts = MatchOptions::default();
    for name in shapes {
        let mesh = load(&name);
        match prepare(&mesh, &opts, &Progress::none()) {
            Ok(p) => {
                let ext = signal_extremities(&mesh, p.channels.last().unwrap(), EXTREMITY_RADIUS * mesh.area().sqrt());
                println!("{name} {}", ext.len());
            }
            Err(e) => println!("{name} error {e}"),
        }
    }
}
