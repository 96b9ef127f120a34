//! Argument parsing and dispatch.

mod align;
mod bench;
mod common;
mod eval_cmd;
mod hks;
mod info;
mod match_cmd;
mod sphere;

use clap::{Parser, Subcommand};

/// Dense point-to-point correspondences between genus-zero triangle meshes.
#[derive(Parser, Debug)]
#[command(name = "cubecorr", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the topology and geometry of a mesh; exit 0 when it is a valid closed genus-zero manifold.
    Info(info::Args),
    /// Map a mesh to the unit sphere and write the embedding (same vertex and face order).
    Sphere(sphere::Args),
    /// Heat kernel signature per vertex, as CSV.
    Hks(hks::Args),
    /// Rotation candidates aligning the spheres of two meshes.
    Align(align::Args),
    /// Dense correspondence between two meshes, written into a directory.
    Match(match_cmd::Args),
    /// Evaluate a match against a ground truth (NGE, CQC; all and border vertices).
    Eval(eval_cmd::Args),
    /// Match and evaluate the shared data sets (cube and equirect), writing a table.
    Bench(bench::Args),
}

/// Runs the CLI and returns the process exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let result = match cli.command {
        Command::Info(a) => info::run(a),
        Command::Sphere(a) => sphere::run(a),
        Command::Hks(a) => hks::run(a),
        Command::Align(a) => align::run(a),
        Command::Match(a) => match_cmd::run(a),
        Command::Eval(a) => eval_cmd::run(a),
        Command::Bench(a) => bench::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            1
        }
    }
}
