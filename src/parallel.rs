//! Fork-join helpers whose answers do not depend on the threads: natively with the `parallel` feature they
//! run on rayon's pool, otherwise (wasm, or the feature off) one after the other. Each job computes what
//! it would compute alone, so the results are the same bits either way.

/// `(a(), b())`, natively (feature `parallel`) on two threads.
pub fn both<A: Send, B: Send>(a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        rayon::join(a, b)
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    {
        (a(), b())
    }
}
