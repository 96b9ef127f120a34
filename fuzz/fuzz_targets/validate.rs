//! Fuzzes validation on arbitrary meshes built from the input: byte 0 = vertex count (0..=63); then per
//! vertex either three small integer coordinates (so that coincident and collinear vertices are common) or,
//! after a 0xFF marker, raw f64 bits (NaN, inf, huge); the rest are faces, 3 bytes each, indices taken
//! modulo `vertices + 2` (so some are out of range). Checks `check_mesh`'s invariants.
#![no_main]
use cubecorr::math::Vec3;
use cubecorr::TriMesh;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&n, mut rest)) = data.split_first() else { return };
    let nv = (n % 64) as usize;
    let mut positions = Vec::with_capacity(nv);
    for _ in 0..nv {
        if rest.first() == Some(&0xFF) && rest.len() >= 25 {
            let f = |k: usize| f64::from_le_bytes(rest[1 + 8 * k..9 + 8 * k].try_into().unwrap());
            positions.push(Vec3::new(f(0), f(1), f(2)));
            rest = &rest[25..];
        } else if rest.len() >= 3 {
            let c = |k: usize| (rest[k] % 8) as f64 - 4.0;
            positions.push(Vec3::new(c(0), c(1), c(2)));
            rest = &rest[3..];
        } else {
            positions.push(Vec3::ZERO);
        }
    }
    let m = nv + 2;
    let faces = rest.chunks_exact(3).map(|c| [c[0] as usize % m, c[1] as usize % m, c[2] as usize % m]).collect();
    cubecorr_fuzz::check_mesh(&TriMesh { positions, faces });
});
