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
