//! Tests that run in headless Chromium under wasm-bindgen-test (`cargo test --target wasm32-unknown-unknown
//! --test web`; see scripts/test.sh). They prove that the crate builds and runs as wasm: mesh reading and
//! validation, the sphere map, and the wasm API's error path.
#![cfg(target_arch = "wasm32")]

#[path = "robustness/corpus.rs"]
mod corpus;

use cubecorr::mesh::generate::{icosphere, sample, torus};
use cubecorr::mesh::io::{read_mesh, write_mesh, Format, ReadOptions};
use cubecorr::mesh::validate;
use cubecorr::sphere::{count_inverted, sphere_map, SphereMapOptions};
use cubecorr::{Error, MeshError, Progress, TriMesh};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

fn open_mesh() -> TriMesh {
    let mut m = icosphere(2);
    m.faces.truncate(m.faces.len() - 3);
    m
}

#[wasm_bindgen_test]
fn every_writable_format_round_trips_in_the_browser() {
    let mesh = icosphere(2);
    for format in [Format::Obj, Format::Off, Format::Ply] {
        let bytes = write_mesh(&mesh, format).expect("write");
        let back = read_mesh(&bytes, None, &ReadOptions::default()).expect("read back");
        assert_eq!(back.mesh.faces, mesh.faces, "{format:?}");
        for (a, b) in back.mesh.positions.iter().zip(&mesh.positions) {
            assert!((*a - *b).length() < 1e-12, "{format:?}");
        }
        validate(&back.mesh).expect("an icosphere is a valid sphere");
    }
}

#[wasm_bindgen_test]
fn validation_names_the_problem_in_the_browser() {
    match validate(&open_mesh()) {
        Err(Error::Mesh(MeshError::Open { loops })) => assert_eq!(loops.len(), 1),
        other => panic!("expected an open-mesh error, got {other:?}"),
    }
    match validate(&torus(1.0, 0.3, 24, 12)) {
        Err(Error::Mesh(MeshError::NotGenusZero { chi, genus })) => assert_eq!((chi, genus), (0, 1)),
        other => panic!("expected a genus error, got {other:?}"),
    }
}

#[wasm_bindgen_test]
fn malformed_bytes_are_errors_not_panics_in_the_browser() {
    let good = write_mesh(&icosphere(1), Format::Ply).unwrap();
    for cut in (0..good.len()).step_by(37) {
        let _ = read_mesh(&good[..cut], Some(Format::Ply), &ReadOptions::default());
    }
    assert!(read_mesh(b"solid x\nfacet normal", Some(Format::Stl), &ReadOptions::default()).is_err());
    assert!(read_mesh(&[0xff; 64], None, &ReadOptions::default()).is_err());
}

#[wasm_bindgen_test]
fn sphere_map_runs_in_the_browser() {
    let mesh = sample("creature-walk").expect("built-in sample");
    let map = sphere_map(&mesh, &SphereMapOptions::default(), &Progress::none()).expect("sphere map");
    assert_eq!(map.positions.len(), mesh.vertex_count());
    assert!(map.positions.iter().all(|p| (p.length() - 1.0).abs() < 1e-9));
    assert_eq!(count_inverted(&map.positions, &mesh.faces), 0);
}

#[wasm_bindgen_test]
fn wasm_api_rejects_an_invalid_mesh_with_its_reason() {
    let bytes = write_mesh(&open_mesh(), Format::Obj).unwrap();
    let err = cubecorr::wasm::Mesh::from_bytes(&bytes, "open.obj").err().expect("an open mesh is refused");
    // A JsError becomes a JS Error object: its message is the validation reason.
    let value = wasm_bindgen::JsValue::from(err);
    let msg = js_sys::Reflect::get(&value, &"message".into()).unwrap().as_string().unwrap();
    assert!(msg.contains("open mesh") && msg.contains("boundary loop"), "{msg}");
    let ok = cubecorr::wasm::Mesh::from_bytes(&write_mesh(&icosphere(2), Format::Obj).unwrap(), "ball.obj").expect("valid");
    assert_eq!(ok.vertex_count(), icosphere(2).vertex_count());
}

// ---------------------------------------------------------------------------------------------------------
// The bad-input corpus of tests/robustness/corpus.rs through the wasm API (issue 7): every class gives an Err
// naming the problem (a JS Error, never a panic: a panic would abort this wasm instance and fail every
// later assertion), and the same instance still matches a valid pair afterwards.

fn js_message(err: wasm_bindgen::JsError) -> String {
    let value = wasm_bindgen::JsValue::from(err);
    js_sys::Reflect::get(&value, &"message".into()).ok().and_then(|m| m.as_string()).unwrap_or_default()
}

fn from_bytes(bytes: &[u8], name: &str) -> Result<cubecorr::wasm::Mesh, String> {
    cubecorr::wasm::Mesh::from_bytes(bytes, name).map_err(js_message)
}

/// A valid match through the wasm API: the page stays usable after the errors.
fn valid_match_still_works() {
    let a = from_bytes(&write_mesh(&icosphere(2), Format::Obj).unwrap(), "a.obj").expect("valid source");
    let b = from_bytes(&write_mesh(&icosphere(2), Format::Ply).unwrap(), "b.ply").expect("valid target");
    let progress = js_sys::Function::new_no_args("return true;");
    let c = cubecorr::wasm::match_meshes(&a, &b, r#"{"levels":[16],"hks_eigenpairs":20}"#, &progress)
        .map_err(js_message)
        .expect("a valid match after the errors");
    assert_eq!(c.forward_vertices().len(), icosphere(2).vertex_count());
}

#[wasm_bindgen_test]
fn wasm_api_names_the_problem_of_every_corpus_case() {
    use corpus::{cases, Expect};
    let mut checked = 0;
    for case in cases() {
        for enc in case.encodings() {
            let name = enc.file_name(case.name);
            let r = from_bytes(&enc.bytes, &name);
            match (case.expect, r) {
                (Expect::Valid, Ok(m)) => assert_eq!(m.face_count(), case.mesh.faces.len(), "{name}"),
                (Expect::Valid, Err(e)) => panic!("{name}: refused: {e}"),
                (Expect::Invalid { .. } | Expect::Unreadable { .. }, Ok(_)) => panic!("{name}: accepted"),
                (Expect::Invalid { keyword, .. }, Err(e)) => {
                    assert!(!e.is_empty() && !e.contains('\n'), "{name}: '{e}'");
                    // STL welding renumbers vertices, so only indexed formats keep the numbers in the message.
                    let word = if enc.indexed { keyword } else { keyword.split(|c: char| c.is_ascii_digit()).next().unwrap().trim() };
                    assert!(e.contains(word), "{name}: '{e}' lacks '{word}'");
                }
                (Expect::Unreadable { keyword, .. }, Err(e)) => assert!(e.contains(keyword), "{name}: '{e}' lacks '{keyword}'"),
            }
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked} files");
    valid_match_still_works();
}

#[wasm_bindgen_test]
fn wasm_api_refuses_malformed_truncated_and_lying_bytes() {
    use corpus::{encodings, huge_headers, random_bytes, wrong_magic};
    // Truncation of every encoding of a valid mesh at ~40 offsets: an error or (text formats) a prefix, which
    // validation then refuses unless it is the whole mesh.
    for enc in encodings(&icosphere(2)) {
        let name = enc.file_name("icosphere2");
        let n = enc.bytes.len();
        for k in 0..40 {
            let cut = k * n / 40;
            if let Ok(m) = from_bytes(&enc.bytes[..cut], &name) {
                assert_eq!(m.face_count(), icosphere(2).face_count(), "{name} cut at {cut} of {n}");
            }
        }
    }
    for (label, format, bytes) in wrong_magic() {
        let e = from_bytes(&bytes, &format!("x.{}", format.extension())).err().unwrap_or_else(|| panic!("{label} accepted"));
        assert!(!e.is_empty(), "{label}");
    }
    for count in [4_999_999u64, u32::MAX as u64, 1_000_000_000_000] {
        for h in huge_headers(count) {
            let e = from_bytes(&h.bytes, &format!("x.{}", h.format.extension()))
                .err()
                .unwrap_or_else(|| panic!("{} = {count} accepted", h.label));
            assert!(e.contains("input too large") || e.contains("cannot read"), "{}: {e}", h.label);
        }
    }
    for seed in 0..8u64 {
        let b = random_bytes(seed, 1000 + 500 * seed as usize);
        for name in ["r.obj", "r.off", "r.ply", "r.stl", "r.gltf", "r.glb", "r.bin"] {
            assert!(from_bytes(&b, name).is_err(), "{name} seed {seed}");
        }
    }
    for (bytes, name) in [(&b""[..], "e.obj"), (b"", "e.ply"), (b"\n\n", "e.off"), (b"", "e.stl"), (b"", "e.glb")] {
        assert!(from_bytes(bytes, name).is_err(), "{name}");
    }
    valid_match_still_works();
}
