//! The `cubecorr` command-line program (native only): inspect meshes, map them to the sphere, compute
//! signatures and alignments, match pairs in batch and evaluate the results.
//!
//! Every command exits 0 on success and non-zero with a one-line reason on stderr otherwise (no backtrace).

#[cfg(not(target_arch = "wasm32"))]
mod cli;

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    std::process::exit(cli::main());
}

#[cfg(target_arch = "wasm32")]
fn main() {}
