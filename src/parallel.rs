//! Fork-join helpers whose answers do not depend on the threads: natively with the `parallel` feature they
//! run on rayon's pool, otherwise (wasm, or the feature off) one after the other. Each job computes what
//! it would compute alone, so the results are the same bits either way.

/// Runs `job(i, chunk)` for every `chunk_len`-element chunk `i` of `buf` (the last one shorter when `buf` is
/// not a whole number of chunks; `chunk_len` 0 counts as 1), natively (feature `parallel`) on rayon's pool,
/// else in order. Each job writes only its own chunk, so the values are the same either way.
pub fn for_each_chunk<T: Send>(buf: &mut [T], chunk_len: usize, job: impl Fn(usize, &mut [T]) + Sync + Send) {
    let chunk_len = chunk_len.max(1);
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        buf.par_chunks_mut(chunk_len).enumerate().for_each(|(i, c)| job(i, c));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    {
        buf.chunks_mut(chunk_len).enumerate().for_each(|(i, c)| job(i, c));
    }
}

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
