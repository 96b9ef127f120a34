//! Robustness of the library on bad and hard input (issue 7): a corpus of malformed files and invalid
//! meshes in every format, allocation bounds under lying headers, size limits, numerically hard but valid
//! meshes for the sphere map, and invariance of the whole pipeline (the slow part is `#[ignore]`d; figures in
//! docs/robustness.md).
//!
//! tests/io.rs and tests/validate.rs already cover the readers' own features and errors, strided truncation,
//! random bytes and mutations of small samples, and validation of in-memory meshes. This file adds: every
//! invalid-mesh class *through every encoding* (OBJ, OFF, binary and ASCII PLY, binary and ASCII STL, glTF,
//! GLB) with the exact `MeshError` variant, truncation of every corpus file, spoiled magic numbers, header
//! counts up to 2^32-1 with the largest allocation measured, limits with the message checked.

#[path = "robustness/corpus.rs"]
mod corpus;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::catch_unwind;

use corpus::*;
use cubecorr::math::Vec3;
use cubecorr::mesh::io::{read_mesh, read_vts, Format, LoadedMesh, ReadOptions};
use cubecorr::mesh::validate::validate;
use cubecorr::{Error, Result, TriMesh};

// ---------------------------------------------------------------------------------------------------------
// A global allocator that records, per thread and only while enabled, the largest single allocation and the
// peak of live bytes. Used to prove that no reader allocates by a count found in a header.

struct Tracking;

thread_local! {
    /// (enabled, largest single request, live bytes, peak live bytes)
    static TRACK: Cell<(bool, usize, isize, isize)> = const { Cell::new((false, 0, 0, 0)) };
}

fn note(delta: isize, request: usize) {
    let _ = TRACK.try_with(|t| {
        let (on, big, live, peak) = t.get();
        if on {
            let live = live + delta;
            t.set((on, big.max(request), live, peak.max(live)));
        }
    });
}

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize, layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize, layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(-(layout.size() as isize), 0);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size as isize - layout.size() as isize, new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Tracking = Tracking;

/// Runs `f` and returns its value with (largest single allocation, peak live bytes) made on this thread.
fn measure<T>(f: impl FnOnce() -> T) -> (T, usize, usize) {
    TRACK.with(|t| t.set((true, 0, 0, 0)));
    let out = f();
    let (_, big, _, peak) = TRACK.with(|t| t.get());
    TRACK.with(|t| t.set((false, 0, 0, 0)));
    (out, big, peak.max(0) as usize)
}

fn unlimited() -> ReadOptions {
    ReadOptions { max_vertices: usize::MAX, max_faces: usize::MAX, ..ReadOptions::default() }
}

fn read_caught(bytes: &[u8], format: Option<Format>, opts: &ReadOptions) -> Result<LoadedMesh> {
    match catch_unwind(|| read_mesh(bytes, format, opts)) {
        Ok(r) => r,
        Err(_) => panic!("reader panicked (format {format:?}, {} bytes)", bytes.len()),
    }
}

// ---------------------------------------------------------------------------------------------------------
// 1. Every invalid-mesh class through every encoding.

#[test]
fn corpus_cases_give_the_named_error_in_every_encoding() {
    for case in cases() {
        // The in-memory mesh first.
        let mem = validate(&case.mesh);
        match case.expect {
            Expect::Valid => assert!(mem.is_ok(), "{}: {mem:?}", case.name),
            Expect::Invalid { variant: v, keyword } | Expect::Unreadable { variant: v, keyword } => {
                let Err(Error::Mesh(e)) = &mem else { panic!("{}: expected {v}, got {mem:?}", case.name) };
                assert_eq!(variant(e), v, "{}: {e}", case.name);
                if matches!(case.expect, Expect::Invalid { .. }) {
                    assert!(e.to_string().contains(keyword), "{}: message '{e}' lacks '{keyword}'", case.name);
                }
            }
        }
        for enc in case.encodings() {
            let what = format!("{} as {}", case.name, enc.label);
            for format in [Some(enc.format), None] {
                let read = read_caught(&enc.bytes, format, &ReadOptions::default());
                match case.expect {
                    Expect::Unreadable { keyword, .. } => match read {
                        Err(Error::Parse { message, .. }) => {
                            assert!(message.contains(keyword), "{what}: '{message}' lacks '{keyword}'")
                        }
                        other => panic!("{what}: expected a parse error, got {other:?}"),
                    },
                    Expect::Valid => {
                        let l = read.unwrap_or_else(|e| panic!("{what}: {e}"));
                        assert!(validate(&l.mesh).is_ok(), "{what}");
                        assert_eq!(l.mesh.faces.len(), case.mesh.faces.len(), "{what}");
                    }
                    Expect::Invalid { variant: v, keyword } => {
                        let l = read.unwrap_or_else(|e| panic!("{what}: the reader refused: {e}"));
                        let e = validate(&l.mesh).expect_err(&what);
                        let Error::Mesh(me) = &e else { panic!("{what}: {e:?}") };
                        assert_eq!(variant(me), v, "{what}: {me}");
                        // Indices survive in indexed formats; STL welding renumbers vertices.
                        if enc.indexed {
                            assert!(e.to_string().contains(keyword), "{what}: '{e}' lacks '{keyword}'");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn empty_and_blank_files_are_refused_by_every_reader() {
    for bytes in [&b""[..], b"\n\n\n", b"   ", b"\xEF\xBB\xBF", b"# only a comment\n"] {
        assert!(matches!(read_caught(bytes, None, &ReadOptions::default()), Err(Error::Parse { .. })), "{bytes:?}");
        for format in Format::ALL {
            let r = read_caught(bytes, Some(format), &ReadOptions::default());
            assert!(matches!(r, Err(Error::Parse { .. })), "{format} {bytes:?}: {r:?}");
        }
        assert!(catch_unwind(|| read_vts(bytes)).is_ok());
    }
    // A header without data, in each text format.
    for (format, bytes) in [
        (Format::Off, &b"OFF\n0 0 0\n"[..]),
        (Format::Ply, b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n"),
        (Format::Stl, b"solid empty\nendsolid empty\n"),
        (Format::Gltf, br#"{"asset":{"version":"2.0"}}"#),
    ] {
        let r = read_caught(bytes, Some(format), &ReadOptions::default());
        assert!(matches!(r, Err(Error::Parse { .. })), "{format}: {r:?}");
    }
}

#[test]
fn random_bytes_are_refused_whatever_the_length() {
    // tests/io.rs checks 400 random files up to 3000 bytes; here lengths that are exactly a binary STL's
    // size for its (random) count, and long files.
    for seed in 0..40u64 {
        let mut b = random_bytes(seed, 84 + 50 * (seed as usize % 7));
        let n = ((b.len() - 84) / 50) as u32;
        b[80..84].copy_from_slice(&n.to_le_bytes());
        // A binary STL of random triangles is a "valid" STL; it must read, and validation must refuse it.
        let l = read_caught(&b, Some(Format::Stl), &ReadOptions::default());
        match l {
            Ok(l) if n > 0 => assert!(validate(&l.mesh).is_err(), "seed {seed}"),
            Ok(_) => panic!("seed {seed}: empty STL accepted"),
            Err(_) => {}
        }
    }
    let big = random_bytes(99, 1 << 20);
    for format in [None, Some(Format::Obj), Some(Format::Off), Some(Format::Ply), Some(Format::Gltf), Some(Format::Glb)] {
        assert!(read_caught(&big, format, &ReadOptions::default()).is_err(), "{format:?}");
    }
}

#[test]
fn every_corpus_file_truncated_fails_cleanly_or_reads_a_prefix() {
    for case in cases() {
        for enc in case.encodings() {
            let full = match read_mesh(&enc.bytes, Some(enc.format), &ReadOptions::default()) {
                Ok(l) => l,
                Err(_) => continue, // unreadable cases: truncation changes nothing
            };
            let len = enc.bytes.len();
            // Every offset of small files, about 60 of large ones (plus the last few bytes).
            let step = (len / 60).max(1);
            let cuts = (0..len).step_by(step).chain(len.saturating_sub(4)..len);
            for cut in cuts {
                let r = read_caught(&enc.bytes[..cut], Some(enc.format), &ReadOptions::default());
                if let Ok(l) = r {
                    let text = matches!(enc.label, "obj" | "off" | "ply-ascii" | "stl-ascii");
                    assert!(text, "{} as {} cut at {cut}/{len} was accepted", case.name, enc.label);
                    assert!(l.mesh.faces.len() <= full.mesh.faces.len());
                    assert!(l.mesh.faces.iter().flatten().all(|&i| i < l.mesh.positions.len()));
                }
            }
        }
    }
}

#[test]
fn wrong_magic_is_refused() {
    for (label, format, bytes) in wrong_magic() {
        let forced = read_caught(&bytes, Some(format), &ReadOptions::default());
        // A parse error (a spoiled ASCII STL is read as binary: its "count" is text, far beyond the size; that
        // is a truncation, not TooLarge).
        assert!(matches!(forced, Err(Error::Parse { .. })), "{label} forced: {forced:?}");
        // Sniffing must not find a valid mesh either (it may pick another reader, which must then fail).
        let sniffed = read_caught(&bytes, None, &ReadOptions::default());
        assert!(sniffed.is_err(), "{label} sniffed: {sniffed:?}");
    }
    // Forcing each *other* format on a valid tetrahedron file.
    let tet = tetrahedron();
    for enc in encodings(&tet) {
        for other in Format::ALL {
            let same = other == enc.format || matches!((other, enc.format), (Format::Gltf, Format::Glb) | (Format::Glb, Format::Gltf));
            let r = read_caught(&enc.bytes, Some(other), &ReadOptions::default());
            if !same {
                // OBJ text happens to parse as nothing but OBJ; no cross-format read may succeed.
                assert!(r.is_err(), "{} read as {other}: {:?}", enc.label, r.map(|l| l.mesh.faces.len()));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// Lying headers: no allocation by a header count.

#[test]
fn header_counts_far_beyond_the_data_do_not_allocate() {
    // With the limits lifted, a header claiming 2^32-1 (or 10^12) elements over a few hundred bytes of data
    // must fail with a parse error after allocating little: at most 1 MiB in one block and 4 MiB live.
    let (v, big, _) = measure(|| vec![1u8; 5 << 20]);
    assert!(big >= 5 << 20 && v.len() == 5 << 20, "the tracking allocator works");
    for count in [u32::MAX as u64, 1_000_000_000_000u64, 4_999_999] {
        for h in huge_headers(count) {
            let (r, big, peak) = measure(|| read_caught(&h.bytes, Some(h.format), &unlimited()));
            println!("{:<20} count {count:>13}: {:>6} bytes in, largest allocation {big:>7}, peak live {peak:>7}: {}", h.label, h.bytes.len(), r.as_ref().err().map(|e| e.to_string()).unwrap_or_default());
            assert!(r.is_err(), "{} ({count}): accepted: {:?}", h.label, r.map(|l| l.mesh.faces.len()));
            assert!(big <= 1 << 20, "{} ({count}): one allocation of {big} bytes", h.label);
            assert!(peak <= 4 << 20, "{} ({count}): {peak} bytes live at the peak", h.label);
            // With the default limits: a too-large count is either TooLarge or a parse error, never a panic.
            let (r, big, _) = measure(|| read_caught(&h.bytes, Some(h.format), &ReadOptions::default()));
            assert!(r.is_err() && big <= 1 << 20, "{} ({count}) with default limits", h.label);
        }
    }
}

#[test]
fn header_counts_above_the_limit_give_too_large_naming_the_limit() {
    let opts = ReadOptions { max_vertices: 1000, max_faces: 2000, ..ReadOptions::default() };
    let mut too_large = 0;
    for h in huge_headers(1_000_000) {
        match read_caught(&h.bytes, Some(h.format), &opts) {
            Err(Error::TooLarge { what, actual, limit }) => {
                too_large += 1;
                assert!(actual > limit, "{}", h.label);
                let msg = Error::TooLarge { what, actual, limit }.to_string();
                assert!(msg.contains("input too large") && msg.contains(&limit.to_string()), "{msg}");
            }
            Err(_) => {}
            Ok(_) => panic!("{} accepted", h.label),
        }
    }
    // At least the plain vertex/face counts of OFF, PLY and STL are refused by the header alone.
    assert!(too_large >= 5, "only {too_large} header cases gave TooLarge");
}

#[test]
fn limits_apply_to_every_encoding_of_a_real_mesh() {
    // tests/io.rs checks a 12-vertex icosahedron; here a 642-vertex sphere in all eight encodings, at the
    // exact boundary (limit = size passes, limit = size - 1 refuses with the counted numbers).
    let m = cubecorr::mesh::generate::icosphere(3);
    let (nv, nf) = (m.positions.len(), m.faces.len());
    for enc in encodings(&m) {
        let exact = ReadOptions { max_vertices: nv, max_faces: nf, ..ReadOptions::default() };
        assert!(read_mesh(&enc.bytes, Some(enc.format), &exact).is_ok(), "{}", enc.label);
        let fewer_v = ReadOptions { max_vertices: nv - 1, ..exact.clone() };
        match read_mesh(&enc.bytes, Some(enc.format), &fewer_v) {
            Err(Error::TooLarge { what, actual, limit }) => {
                assert!(what.contains("vert"), "{}: {what}", enc.label);
                assert!(actual >= nv as u64 && limit == nv as u64 - 1, "{}: {actual} {limit}", enc.label);
            }
            other => panic!("{}: {other:?}", enc.label),
        }
        let fewer_f = ReadOptions { max_faces: nf - 1, ..exact.clone() };
        match read_mesh(&enc.bytes, Some(enc.format), &fewer_f) {
            Err(Error::TooLarge { what, limit, .. }) => {
                assert!(what.contains("face") || what.contains("triangle") || what.contains("ind"), "{}: {what}", enc.label);
                assert_eq!(limit, nf as u64 - 1, "{}", enc.label);
            }
            other => panic!("{}: {other:?}", enc.label),
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// 4. Valid but numerically hard meshes: the sphere map gives 0 inverted triangles or a clear NumericalError.

/// Splits face `f` = (a, b, c) at `p = (1/2 - eps/2) a + (1/2 - eps/2) b + eps c`: (a, b, p) is a sliver whose
/// angle at `p` tends to 180 degrees as `eps -> 0`.
fn split_near_edge(m: &mut TriMesh, f: usize, eps: f64) {
    let [a, b, c] = m.faces[f];
    let (pa, pb, pc) = (m.positions[a], m.positions[b], m.positions[c]);
    let p = m.positions.len();
    m.positions.push((0.5 - 0.5 * eps) * (pa + pb) + eps * pc);
    m.faces[f] = [a, b, p];
    m.faces.push([b, c, p]);
    m.faces.push([c, a, p]);
}

/// Splits the edge (a, b) at `a + t (b - a)` (both faces): with a tiny `t` the new vertex nearly duplicates
/// `a` and the two faces at it are needles.
fn split_edge(m: &mut TriMesh, a: usize, b: usize, t: f64) {
    let mid = m.positions.len();
    m.positions.push(m.positions[a] + t * (m.positions[b] - m.positions[a]));
    let n = m.faces.len();
    for f in 0..n {
        let face = m.faces[f];
        for k in 0..3 {
            let (u, w, x) = (face[k], face[(k + 1) % 3], face[(k + 2) % 3]);
            if (u, w) == (a, b) || (u, w) == (b, a) {
                m.faces[f] = [u, mid, x];
                m.faces.push([mid, w, x]);
                break;
            }
        }
    }
}

/// A capped cylinder as CAD programs export it to STL: one row of side quads (aspect ~ 1:12) and caps
/// fan-triangulated from one rim vertex (needles of angle ~ 360/n degrees).
fn stl_cylinder(n: usize, radius: f64, height: f64) -> TriMesh {
    let mut positions = Vec::new();
    for ring in 0..2 {
        for i in 0..n {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            positions.push(Vec3::new(radius * t.cos(), radius * t.sin(), ring as f64 * height));
        }
    }
    let mut faces = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        faces.push([i, j, n + j]);
        faces.push([i, n + j, n + i]);
    }
    for i in 1..n - 1 {
        faces.push([0, i + 1, i]); // bottom, facing -z
        faces.push([n, n + i, n + i + 1]); // top, facing +z
    }
    TriMesh::new(positions, faces)
}

/// A sphere mesh with very uneven triangle sizes: a Moebius transformation (stereographic scaling by `k`)
/// of a tilted icosphere, then stretched 2x along x. Edge lengths vary by about `k^2`.
fn uneven_sphere(subdivisions: u32, k: f64) -> TriMesh {
    let mut m = cubecorr::mesh::generate::icosphere(subdivisions);
    let rot = cubecorr::math::Mat3::from_euler(glam::EulerRot::XYZ, 0.3, 0.7, 0.2);
    for p in m.positions.iter_mut() {
        let q = rot * *p;
        let d = 1.0 - q.z;
        let (x, y) = (k * q.x / d, k * q.y / d);
        let r2 = x * x + y * y;
        *p = Vec3::new(2.0 * 2.0 * x / (r2 + 1.0), 2.0 * y / (r2 + 1.0), (r2 - 1.0) / (r2 + 1.0));
    }
    m
}

fn hard_meshes() -> Vec<(&'static str, TriMesh)> {
    use cubecorr::mesh::generate::icosphere;
    let mut out = Vec::new();
    for (name, eps) in [("slivers eps=1e-3", 1e-3), ("slivers eps=1e-6", 1e-6)] {
        let mut m = icosphere(3);
        for f in (0..m.faces.len()).step_by(3) {
            split_near_edge(&mut m, f, eps);
        }
        out.push((name, m));
    }
    for (name, t) in [("near-duplicate vertices t=1e-4", 1e-4), ("near-duplicate vertices t=1e-7", 1e-7)] {
        let mut m = icosphere(3);
        let mut used = vec![false; m.positions.len()];
        let edges: Vec<(usize, usize)> = m.faces.iter().map(|f| (f[0], f[1])).collect();
        for (a, b) in edges {
            if !used[a] && !used[b] {
                used[a] = true;
                used[b] = true;
                split_edge(&mut m, a, b, t);
            }
        }
        out.push((name, m));
    }
    out.push(("STL cylinder n=64", stl_cylinder(64, 0.5, 2.0)));
    out.push(("STL cylinder n=200 (needles 1.8 deg, sides 1:64)", stl_cylinder(200, 0.5, 10.0)));
    out.push(("uneven sizes k=10", uneven_sphere(4, 10.0)));
    out.push(("uneven sizes k=40", uneven_sphere(4, 40.0)));
    out
}

/// The property: `Ok` with no inverted triangle (and the diagnostics say so), or a `NumericalError`.
fn check_sphere_map(name: &str, m: &TriMesh) -> std::result::Result<String, String> {
    use cubecorr::sphere::{count_inverted, sphere_map, SphereMapOptions};
    validate(m).map_err(|e| format!("{name}: test mesh is invalid: {e}"))?;
    let r = catch_unwind(|| sphere_map(m, &SphereMapOptions::default(), &cubecorr::Progress::none()))
        .map_err(|_| format!("{name}: sphere_map panicked"))?;
    match r {
        Ok(map) => {
            let inverted = count_inverted(&map.positions, &m.faces);
            let unit = map.positions.iter().all(|p| p.is_finite() && (p.length() - 1.0).abs() < 1e-9);
            if !unit {
                return Err(format!("{name}: non-unit or non-finite sphere positions"));
            }
            if inverted != map.diagnostics.inverted_final {
                return Err(format!("{name}: diagnostics say {} inverted, there are {inverted}", map.diagnostics.inverted_final));
            }
            if inverted > 0 {
                return Err(format!("{name}: Ok with {inverted} inverted triangles (of {})", m.faces.len()));
            }
            let d = &map.diagnostics;
            Ok(format!(
                "{name}: {} faces, ok, 0 inverted; initial map {} ({} inverted, distortion {:.3}), {} authalic \
                 iterations, {} patches, area distortion {:.3}; fallback because: {}",
                m.faces.len(),
                d.initial_map,
                d.inverted_after_cmcf,
                d.area_distortion_cmcf,
                d.authalic_iterations,
                d.untangle_patches,
                d.area_distortion_final,
                d.fallback_reason.as_deref().unwrap_or("-")
            ))
        }
        Err(Error::Numerical(e)) => Ok(format!("{name}: refused: {e}")),
        Err(e) => Err(format!("{name}: unexpected error {e:?}")),
    }
}

#[test]
fn hard_meshes_are_valid_inputs() {
    for (name, m) in hard_meshes() {
        let r = validate(&m);
        assert!(r.is_ok(), "{name}: {r:?}");
        // They are hard: the smallest angle is below 2 degrees or the area ratio above 1e3.
        let areas = m.face_areas();
        let (lo, hi) = areas.iter().fold((f64::MAX, 0.0f64), |(l, h), &a| (l.min(a), h.max(a)));
        let min_angle = m.faces.iter().map(|f| {
            let p = [m.positions[f[0]], m.positions[f[1]], m.positions[f[2]]];
            (0..3).map(|k| (p[(k + 1) % 3] - p[k]).angle_between(p[(k + 2) % 3] - p[k])).fold(f64::MAX, f64::min)
        }).fold(f64::MAX, f64::min);
        println!("{name}: {} vertices, area ratio {:.1e}, smallest angle {:.2e} deg", m.positions.len(), hi / lo, min_angle.to_degrees());
        assert!(min_angle.to_degrees() < 2.0 || hi / lo > 1e3, "{name} is not hard");
    }
}

/// Sphere-maps the hard meshes whose names start with one of `prefixes`; returns one line per mesh that failed
/// the property of [`check_sphere_map`] or was refused. Since the Tutte fallback of `sphere_map`
/// (src/sphere/tutte.rs) no hard mesh may be refused.
fn sphere_map_problems(prefixes: &[&str]) -> Vec<String> {
    hard_meshes()
        .into_iter()
        .filter(|(n, _)| prefixes.iter().any(|p| n.starts_with(p)))
        .filter_map(|(n, m)| match check_sphere_map(n, &m) {
            Ok(s) if s.contains("refused") => Some(s),
            Ok(s) => {
                println!("{s}");
                None
            }
            Err(e) => Some(e),
        })
        .collect()
}

#[test]
fn sphere_map_on_slivers_and_near_duplicates() {
    let problems = sphere_map_problems(&["slivers", "near-duplicate"]);
    assert!(problems.is_empty(), "{problems:#?}");
}

/// Together with the test above this covers every mesh of `hard_meshes` (each is mapped once).
#[test]
fn sphere_map_maps_stl_needles_and_uneven_sizes_without_refusing() {
    let problems = sphere_map_problems(&["STL", "uneven"]);
    assert!(problems.is_empty(), "{problems:#?}");
}

// ---------------------------------------------------------------------------------------------------------
// Seeds for the cargo-fuzz targets (fuzz/): `CUBECORR_FUZZ_SEED_DIR=fuzz/corpus cargo test --test robustness
// write_fuzz_seeds -- --ignored` (scripts/fuzz.sh does it).

#[test]
#[ignore = "writes files; run by scripts/fuzz.sh"]
fn write_fuzz_seeds() {
    let Ok(root) = std::env::var("CUBECORR_FUZZ_SEED_DIR") else {
        println!("CUBECORR_FUZZ_SEED_DIR is not set: nothing written");
        return;
    };
    let root = std::path::PathBuf::from(root);
    let target_of = |f: Format| match f {
        Format::Obj => "read_obj",
        Format::Off => "read_off",
        Format::Ply => "read_ply",
        Format::Stl => "read_stl",
        Format::Gltf => "read_gltf",
        Format::Glb => "read_glb",
    };
    let mut n = 0;
    let mut put = |target: &str, name: &str, bytes: &[u8]| {
        let d = root.join(target);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), bytes).unwrap();
        n += 1;
    };
    // Small meshes only (libFuzzer mutates better on short inputs).
    for case in cases().into_iter().filter(|c| c.mesh.faces.len() <= 100) {
        for enc in case.encodings() {
            put(target_of(enc.format), &enc.file_name(case.name), &enc.bytes);
            put("read_sniffed", &enc.file_name(case.name), &enc.bytes);
        }
    }
    for (label, format, bytes) in wrong_magic() {
        put(target_of(format), &format!("magic-{label}"), &bytes);
    }
    for h in huge_headers(1 << 31) {
        put(target_of(h.format), &format!("huge-{}", h.label), &h.bytes);
    }
    put("read_vts", "simple.vts", b"1\n2\n3\n");
    put("read_vts", "columns.vts", b"1 0.5 0.5\n\n4 extra\r\n12\n");
    // validate: byte 0 = vertex count, then coordinates (3 small ints each), then faces (3 bytes each).
    let tet = tetrahedron();
    let mut b = vec![4u8];
    for p in &tet.positions {
        b.extend(p.to_array().iter().map(|c| (*c as i64 + 4) as u8));
    }
    for f in &tet.faces {
        b.extend(f.iter().map(|&i| i as u8));
    }
    put("validate", "tetrahedron", &b);
    let mut open = b.clone();
    open.truncate(open.len() - 3);
    put("validate", "open", &open);
    println!("wrote {n} seed files under {}", root.display());
}

// ---------------------------------------------------------------------------------------------------------
// 5. Invariance of the whole pipeline on generated shapes (slow: #[ignore]; figures in docs/robustness.md).
//    cargo test --release --test robustness invariance -- --ignored --nocapture

mod invariance {
    use super::*;
    use cubecorr::eval::{border_vertices, GroundTruth, SEED_BORDER_MARGIN};
    use cubecorr::evaluate::evaluate_forward;
    use cubecorr::mesh::generate::{creature, pose, CreatureParams, Pose};
    use cubecorr::nearest_point::SurfacePoint;
    use cubecorr::pipeline::{run, MatchOptions, MatchResult};
    use cubecorr::Progress;

    fn options() -> MatchOptions {
        MatchOptions { levels: vec![16, 32, 64], hks_eigenpairs: 60, ..Default::default() }
    }

    /// Source walking, target sitting: the same creature (resolution 40, 1 249 vertices), identity truth.
    fn pair() -> (TriMesh, TriMesh) {
        let params = CreatureParams::default();
        let rest = creature(&params, 40);
        (pose(&rest, &params, &Pose::walk()), pose(&rest, &params, &Pose::sit()))
    }

    fn matched(src: &TriMesh, tgt: &TriMesh) -> MatchResult {
        run(src, tgt, &options(), &Progress::none()).expect("pipeline")
    }

    /// Mean NGE (all vertices) of `r`'s forward map against `truth`.
    fn nge(src: &TriMesh, tgt: &TriMesh, r: &MatchResult, truth: &GroundTruth) -> f64 {
        let mut border = vec![false; src.vertex_count()];
        for v in border_vertices(&r.source_sphere_initial, SEED_BORDER_MARGIN) {
            border[v] = true;
        }
        evaluate_forward(tgt, &r.forward, &border, truth, &Progress::none()).expect("evaluate").all.mean
    }

    fn point(m: &TriMesh, p: &SurfacePoint) -> Vec3 {
        let [a, b, c] = m.faces[p.face];
        p.bary[0] * m.positions[a] + p.bary[1] * m.positions[b] + p.bary[2] * m.positions[c]
    }

    #[test]
    #[ignore = "slow (about 10 pipeline runs); figures in docs/robustness.md"]
    fn invariance_rigid_motion_and_scale() {
        let (src, tgt) = pair();
        let base = matched(&src, &tgt);
        let e0 = nge(&src, &tgt, &base, &GroundTruth::Identity);
        println!("baseline NGE {e0:.4}");
        let rot = cubecorr::math::Mat3::from_euler(glam::EulerRot::ZYX, 1.1, -0.6, 2.4);
        let shift = Vec3::new(3.0, -7.0, 0.5);
        let cases: Vec<(String, TriMesh, TriMesh)> = vec![
            ("target rotated + translated".into(), src.clone(), tgt.transformed(|p| rot * p + shift)),
            ("source rotated + translated".into(), src.transformed(|p| rot * p + shift), tgt.clone()),
            ("target scaled 1e-3".into(), src.clone(), tgt.transformed(|p| 1e-3 * p)),
            ("target scaled 1e3".into(), src.clone(), tgt.transformed(|p| 1e3 * p)),
            ("both scaled 1e-3 / 1e3".into(), src.transformed(|p| 1e-3 * p), tgt.transformed(|p| 1e3 * p)),
        ];
        for (name, s, t) in cases {
            let r = matched(&s, &t);
            let e = nge(&s, &t, &r, &GroundTruth::Identity);
            // Same map up to the motion: compare the forward points on the (untransformed) target.
            let scale = 1.0 / tgt.area().sqrt();
            let d: Vec<f64> = r.forward.iter().zip(&base.forward).map(|(p, q)| (point(&tgt, p) - point(&tgt, q)).length() * scale).collect();
            let mean_d = d.iter().sum::<f64>() / d.len() as f64;
            println!("{name}: NGE {e:.4} (baseline {e0:.4}), forward points moved by mean {mean_d:.2e} max {:.2e} sqrt(area)", d.iter().cloned().fold(0.0, f64::max));
            assert!((e - e0).abs() < 0.25 * e0 + 0.01, "{name}: NGE {e} vs {e0}");
        }
    }

    #[test]
    fn invariance_vertex_order_permutation() {
        let (src, tgt) = pair();
        let base = matched(&src, &tgt);
        // perm[old] = new for the source vertices; faces reversed in order and rotated in their corners.
        let n = src.vertex_count();
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = Rng(17);
        for i in (1..n).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let mut perm = vec![0; n];
        for (new, &old) in order.iter().enumerate() {
            perm[old] = new;
        }
        let positions = order.iter().map(|&old| src.positions[old]).collect();
        let faces = src.faces.iter().rev().map(|f| [perm[f[1]], perm[f[2]], perm[f[0]]]).collect();
        let psrc = TriMesh::new(positions, faces);
        let r = matched(&psrc, &tgt);
        let scale = 1.0 / tgt.area().sqrt();
        let d: Vec<f64> = (0..n).map(|old| (point(&tgt, &r.forward[perm[old]]) - point(&tgt, &base.forward[old])).length() * scale).collect();
        let mean_d = d.iter().sum::<f64>() / n as f64;
        let max_d = d.iter().cloned().fold(0.0, f64::max);
        let e0 = nge(&src, &tgt, &base, &GroundTruth::Identity);
        let truth = GroundTruth::Pairs { src: (0..n).map(|old| perm[old]).collect(), tgt: (0..n).collect() };
        let e = nge(&psrc, &tgt, &r, &truth);
        println!("permuted source: NGE {e:.4} (baseline {e0:.4}); map moved by mean {mean_d:.2e} max {max_d:.2e} sqrt(area)");
        assert!((e - e0).abs() < 0.25 * e0 + 0.01, "NGE {e} vs {e0}");
        assert!(mean_d < 0.05, "the map does not permute with the vertices: mean {mean_d}");
    }

    #[test]
    #[ignore = "slow (5 pipeline runs); figures in docs/robustness.md"]
    fn nge_grows_smoothly_with_noise() {
        let (src, tgt) = pair();
        let h = tgt.mean_edge_length();
        let mut rng = Rng(5);
        let noise: Vec<Vec3> = (0..tgt.vertex_count()).map(|_| Vec3::new(rng.normal(), rng.normal(), rng.normal())).collect();
        let mut figures = Vec::new();
        for sigma in [0.0, 0.02, 0.05, 0.1, 0.2] {
            let t = TriMesh::new(tgt.positions.iter().zip(&noise).map(|(p, n)| *p + sigma * h * *n).collect(), tgt.faces.clone());
            if let Err(e) = validate(&t) {
                println!("sigma {sigma}: noisy mesh invalid ({e}), skipped");
                continue;
            }
            let r = matched(&src, &t);
            // Evaluate on the clean target (the noise is a measurement error, not a new shape).
            let mut border = vec![false; src.vertex_count()];
            for v in border_vertices(&r.source_sphere_initial, SEED_BORDER_MARGIN) {
                border[v] = true;
            }
            let e = evaluate_forward(&tgt, &r.forward, &border, &GroundTruth::Identity, &Progress::none()).unwrap().all.mean;
            println!("noise sigma {sigma:.2} x mean edge: NGE {e:.4}");
            figures.push((sigma, e));
        }
        let e0 = figures[0].1;
        for w in figures.windows(2) {
            // Smooth growth: no jump larger than the baseline plus 0.05 between neighbouring noise levels.
            assert!(w[1].1 - w[0].1 < e0 + 0.05, "NGE jumps from {:?} to {:?}", w[0], w[1]);
        }
    }
}

/// Large meshes for the peak-RSS measurements of docs/robustness.md:
/// `CUBECORR_LARGE_DIR=/tmp cargo test --release --test robustness write_large_meshes -- --ignored`.
#[test]
#[ignore = "writes large files; used for the peak-RSS figures"]
fn write_large_meshes() {
    use cubecorr::mesh::generate::{creature, icosphere, pose, CreatureParams, Pose};
    use cubecorr::mesh::io::write_mesh;
    let Ok(dir) = std::env::var("CUBECORR_LARGE_DIR") else {
        println!("CUBECORR_LARGE_DIR is not set: nothing written");
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    let params = CreatureParams::default();
    let res: usize = std::env::var("CUBECORR_LARGE_RES").ok().and_then(|s| s.parse().ok()).unwrap_or(300);
    let rest = creature(&params, res);
    // ~200 000 vertices: icosphere(7) (163 842) with every 9th face split at its centroid, then two smooth
    // radial bump fields (the pair, identity ground truth).
    let bumpy = |amp: f64| {
        let mut m = icosphere(7);
        for f in (0..327_680).step_by(9) {
            let [a, b, c] = m.faces[f];
            let p = m.positions.len();
            m.positions.push((m.positions[a] + m.positions[b] + m.positions[c]).normalize());
            m.faces[f] = [a, b, p];
            m.faces.push([b, c, p]);
            m.faces.push([c, a, p]);
        }
        for q in m.positions.iter_mut() {
            *q *= 1.0 + amp * (3.0 * q.x).sin() * (2.0 * q.y).cos() + 0.3 * amp * (4.0 * q.z).sin();
        }
        m
    };
    let meshes = [
        ("icosphere7.ply".to_string(), icosphere(7)),
        ("bumpy200k-a.ply".to_string(), bumpy(0.15)),
        ("bumpy200k-b.ply".to_string(), bumpy(0.25)),
        (format!("creature{res}-walk.ply"), pose(&rest, &params, &Pose::walk())),
        (format!("creature{res}-sit.ply"), pose(&rest, &params, &Pose::sit())),
    ];
    for (name, m) in meshes {
        let name = name.as_str();
        if let Err(e) = validate(&m) {
            // mesh::generate::creature gives open meshes above resolution ~400 (4 loops of 62 edges).
            println!("{name}: the generated mesh is invalid, not written: {e}");
            continue;
        }
        std::fs::write(dir.join(name), write_mesh(&m, Format::Ply).unwrap()).unwrap();
        println!("{name}: {} vertices, {} faces", m.vertex_count(), m.face_count());
    }
}

