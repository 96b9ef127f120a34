//! Tests that run in headless Chromium under wasm-bindgen-test (`cargo test --target wasm32-unknown-unknown
//! --test web`; see scripts/test.sh). They prove that the crate builds and runs as wasm: mesh reading and
//! validation, the sphere map, and the wasm API's error path.
#![cfg(target_arch = "wasm32")]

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
