//! The `cubecorr` command-line program (native only): inspect meshes, map them to the sphere, compute
//! signatures and alignments, match pairs in batch and evaluate the results.
//!
//! Every command exits 0 on success and non-zero with a one-line reason on stderr otherwise (no backtrace).

#[cfg(not(target_arch = "wasm32"))]
mod cli;

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    restore_default_sigpipe();
    std::process::exit(cli::main());
}

/// Rust ignores SIGPIPE, so printing into a closed pipe (`cubecorr eval ... | head -2`) would panic in
/// `println!`. A command-line filter should instead end quietly, as other Unix tools do: restore the
/// default action.
#[cfg(unix)]
fn restore_default_sigpipe() {
    extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: `signal` is the C library's; SIGPIPE and SIG_DFL have these values on every Unix Rust
    // supports; called once at start-up before any thread exists.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

#[cfg(all(not(unix), not(target_arch = "wasm32")))]
fn restore_default_sigpipe() {}

#[cfg(target_arch = "wasm32")]
fn main() {}
