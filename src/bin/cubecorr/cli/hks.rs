//! `cubecorr hks MESH -o OUT.csv [--times ...] [--k 200]`.

use std::fmt::Write as _;
use std::path::PathBuf;

use cubecorr::hks::{HksOptions, HksSolver};
use cubecorr::mesh::validate;
use cubecorr::{Progress, Result};

use super::common::{load, Stopwatch};

/// Arguments of `hks`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input mesh (closed, genus zero).
    mesh: PathBuf,
    /// Output CSV: a header row (`t=...` per time), then one row per vertex in file order.
    #[arg(short, long)]
    output: PathBuf,
    /// Diffusion times on the unit-area shape (comma separated). Default 1,0.5,0.25,0.125,0.0625,0.01.
    #[arg(long, value_delimiter = ',')]
    times: Option<Vec<f64>>,
    /// Number of eigenpairs.
    #[arg(long, default_value_t = 200)]
    k: usize,
}

pub fn run(args: Args) -> Result<i32> {
    let mut clock = Stopwatch::start();
    let loaded = load(&args.mesh)?;
    validate(&loaded.mesh)?;
    let mut opts = HksOptions { k: args.k, ..HksOptions::default() };
    if let Some(t) = args.times {
        opts.times = t;
    }
    let solver = HksSolver::new(&loaded.mesh, &opts, &Progress::none())?;
    let eig_s = clock.lap();
    let columns = solver.evaluate_many(&opts.times);
    let mut csv = String::new();
    let header: Vec<String> = opts.times.iter().map(|t| format!("t={t}")).collect();
    csv.push_str(&header.join(","));
    csv.push('\n');
    for v in 0..loaded.mesh.vertex_count() {
        for (i, c) in columns.iter().enumerate() {
            if i > 0 {
                csv.push(',');
            }
            let _ = write!(csv, "{:e}", c[v]);
        }
        csv.push('\n');
    }
    std::fs::write(&args.output, csv)?;
    eprintln!(
        "{} vertices, {} eigenpairs (max residual {:.1e}) in {:.3} s; wrote {}",
        loaded.mesh.vertex_count(),
        solver.eigenpairs().len(),
        solver.eigenpairs().max_residual(),
        eig_s,
        args.output.display()
    );
    Ok(0)
}
