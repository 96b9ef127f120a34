//! The `cubecorr` command-line program (native only).
#[cfg(not(target_arch = "wasm32"))]
fn main() {
    println!("cubecorr");
}
#[cfg(target_arch = "wasm32")]
fn main() {}
