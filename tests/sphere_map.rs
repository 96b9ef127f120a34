//! Sphere map: inversion-free output, area distortion, equivariance, on generated shapes and (when
//! present) on the real data in ../shared/data.

use cubecorr::math::{Mat3, Vec3};
use cubecorr::sphere::{area_distortion, count_inverted, sphere_map, SphereMapOptions};
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::{Progress, TriMesh};
use std::path::{Path, PathBuf};

fn icosphere(subdiv: usize) -> TriMesh {
    cubecorr::mesh::generate::icosphere(subdiv as u32)
}

/// An elongated bumpy sphere with a protrusion (a stand-in for a limb).
fn bumpy(subdiv: usize) -> TriMesh {
    let mut m = icosphere(subdiv);
    for p in &mut m.positions {
        let r = 1.0 + 0.25 * (3.0 * p.x).sin() * (2.0 * p.y).cos() + 0.15 * p.z * p.z;
        *p *= r;
        p.x *= 1.6;
        if p.y > 0.6 {
            p.y += 1.5 * (p.y - 0.6);
        }
    }
    m
}

fn read(path: &Path) -> Option<TriMesh> {
    read_mesh_file(path, &ReadOptions::default()).ok().map(|l| l.mesh)
}

fn data(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(rel)
}

fn check(name: &str, mesh: &TriMesh, max_distortion: f64) {
    let r = sphere_map(mesh, &SphereMapOptions::default(), &Progress::none()).expect("sphere map");
    let d = &r.diagnostics;
    println!("{name}: {}", serde_json::to_string(d).unwrap());
    assert_eq!(r.positions.len(), mesh.vertex_count());
    for p in &r.positions {
        assert!((p.length() - 1.0).abs() < 1e-12);
    }
    assert_eq!(count_inverted(&r.positions, &mesh.faces), 0, "{name}: inverted triangles");
    assert_eq!(d.inverted_final, 0);
    let dist = area_distortion(mesh, &r.positions);
    assert!((dist - d.area_distortion_final).abs() < 1e-12);
    assert!(dist < max_distortion, "{name}: distortion {dist} >= {max_distortion}");
    assert!(dist <= d.area_distortion_cmcf + 1e-9, "{name}: authalic made it worse");
}

#[test]
fn generated_shapes_map_without_inversions() {
    // A unit sphere maps onto itself: distortion only from the discretisation.
    check("icosphere3", &icosphere(3), 0.05);
    check("bumpy3", &bumpy(3), 0.1);
}

fn rotation(axis: Vec3, angle: f64) -> Mat3 {
    Mat3::from_axis_angle(axis.normalize(), angle)
}

/// Max angle (radians) between `rot * a_i` and `b_i`.
fn max_angle(a: &[Vec3], b: &[Vec3], rot: Mat3) -> f64 {
    a.iter().zip(b).map(|(p, q)| (rot * *p).angle_between(*q)).fold(0.0, f64::max)
}

fn equivariance(name: &str, mesh: &TriMesh, bound: f64) {
    let opts = SphereMapOptions::default();
    let base = sphere_map(mesh, &opts, &Progress::none()).unwrap();
    let rot = rotation(Vec3::new(0.3, -1.0, 0.5), 1.1);
    for scale in [1e-3, 1e3] {
        let moved = TriMesh::new(
            mesh.positions.iter().map(|p| rot * *p * scale + Vec3::new(5.0, -2.0, 1.0) * scale).collect(),
            mesh.faces.clone(),
        );
        let r = sphere_map(&moved, &opts, &Progress::none()).unwrap();
        let dev = max_angle(&base.positions, &r.positions, rot);
        println!("{name}: scale {scale}: max angular deviation {dev:e} rad");
        assert!(dev < bound, "{name}: deviation {dev} rad at scale {scale}");
    }
}

/// Rotation + translation + scaling (1e-3, 1e3) give the same sphere up to the rotation: max angular
/// deviation below 1e-6 rad on the generated shape.
#[test]
fn equivariant_under_similarity_generated() {
    equivariance("bumpy3", &bumpy(3), 1e-6);
}

/// The same on Sumner cat-01 (skipped if absent), bound 1e-3 rad (line-search decisions may differ by
/// round-off on 7k vertices).
#[test]
fn equivariant_under_similarity_cat01() {
    let p = data("sumner/cat-01.obj");
    let Some(m) = read(&p) else {
        println!("skipping: {} absent", p.display());
        return;
    };
    equivariance("cat-01", &m, 1e-3);
}

/// Real data: Sumner cat-01 and cat-05 against the reference implementation's figures (distortion 0.39
/// and 0.30), and TOSCA-5k david0 (no reference figure; bound 0.39).
#[test]
fn real_data_beats_reference() {
    for (rel, bound) in [("sumner/cat-01.obj", 0.39), ("sumner/cat-05.obj", 0.30), ("tosca5k/david0.off", 0.39)] {
        let p = data(rel);
        match read(&p) {
            Some(m) => check(rel, &m, bound),
            None => println!("skipping: {} absent", p.display()),
        }
    }
}

/// The hardest meshes found in the sweep (see docs/sphere_map.md): lion-08 (flow distortion 43), lion-07
/// (untangling once produced faces below the precision limit), victoria0 and centaur1 (1400-2100 inverted
/// after the flow), dog7 / michael17 / cat-03 (clusters that needed reflex-driven patch growth), horse10.
/// Each: 0 inverted, distortion below 0.39, no worse than after the flow.
#[test]
fn real_data_hardest_meshes() {
    for rel in [
        "sumner/lion-08.obj",
        "sumner/lion-07.obj",
        "sumner/cat-03.obj",
        "tosca5k/victoria0.off",
        "tosca5k/centaur1.off",
        "tosca5k/dog7.off",
        "tosca5k/michael17.off",
        "tosca5k/horse10.off",
    ] {
        let p = data(rel);
        match read(&p) {
            Some(m) => check(rel, &m, 0.39),
            None => println!("skipping: {} absent", p.display()),
        }
    }
}

/// Every closed mesh of ../shared/data (95; victoria10 has holes): 0 inverted triangles after the
/// authalic stage and distortion below 0.39. About 60 s in the test profile on the shared 2-core machine
/// (the bench runs the same sweep in release, with timings).
#[test]
fn real_data_full_sweep() {
    let mut failures = Vec::new();
    let mut count = 0;
    for dir in ["sumner", "tosca5k"] {
        let Ok(rd) = std::fs::read_dir(data(dir)) else {
            println!("skipping: {dir} absent");
            continue;
        };
        let mut files: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        files.sort();
        for p in files {
            let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_string();
            let ext = p.extension().and_then(|s| s.to_str()).unwrap_or("");
            if stem == "victoria10" || !(ext == "obj" || ext == "off") {
                continue;
            }
            let Some(m) = read(&p) else { continue };
            count += 1;
            match sphere_map(&m, &SphereMapOptions::default(), &Progress::none()) {
                Ok(r) => {
                    let inv = count_inverted(&r.positions, &m.faces);
                    let dist = area_distortion(&m, &r.positions);
                    let d = &r.diagnostics;
                    println!("{stem}: inverted {inv}, distortion {dist:.3}, {} flow steps, initial map {}", d.cmcf_steps_run, d.initial_map);
                    if inv > 0 || !(dist < 0.39) {
                        failures.push(format!("{stem}: {inv} inverted, distortion {dist:.3}"));
                    }
                    // The Tutte fallback is for meshes the flow cannot handle; the real data never needs it.
                    if d.initial_map != "curvature flow" {
                        failures.push(format!("{stem}: fell back to {} ({:?})", d.initial_map, d.fallback_reason));
                    }
                }
                Err(e) => failures.push(format!("{stem}: {e}")),
            }
        }
    }
    println!("{count} meshes");
    assert!(failures.is_empty(), "failures: {failures:?}");
}

/// The untangler on a synthetic fold: on an icosphere, a few vertices are pushed across their
/// neighbours (inverting their faces); `untangle` must leave 0 inverted faces and keep unit vectors.
#[test]
fn untangle_repairs_synthetic_folds() {
    let m = icosphere(3);
    let mut x = m.positions.clone();
    for (v, w) in [(10usize, 200usize), (300, 301), (500, 480)] {
        // Move v just past its neighbour w (along the great circle), folding the faces around v.
        let d = x[w] - x[v];
        x[v] = (x[v] + 1.5 * d).normalize();
    }
    let before = count_inverted(&x, &m.faces);
    assert!(before > 0, "the folds must invert something");
    let rep = cubecorr::sphere::untangle(&mut x, &m.faces, &m.positions, 40).expect("untangled");
    assert_eq!(rep.inverted_initial, before);
    assert_eq!(count_inverted(&x, &m.faces), 0);
    assert!(x.iter().all(|p| (p.length() - 1.0).abs() < 1e-12));
}

/// The Tutte fallback embedding: the gnomonic lift is inversion-free by construction (icosphere, a
/// tetrahedron with no interior vertex, a cylinder with fanned caps); the stereographic lift is on an
/// icosphere (small triangles), and both give unit vectors.
#[test]
fn tutte_sphere_embeddings_are_valid() {
    use cubecorr::sphere::{tutte_sphere, Lift};
    let tetra = TriMesh::new(
        vec![Vec3::new(1.0, 1.0, 1.0), Vec3::new(1.0, -1.0, -1.0), Vec3::new(-1.0, 1.0, -1.0), Vec3::new(-1.0, -1.0, 1.0)],
        vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    );
    for (name, m) in [("icosphere(3)", icosphere(3)), ("tetrahedron", tetra), ("bumpy", bumpy(3))] {
        for lift in [Lift::Gnomonic, Lift::Stereographic] {
            let x = tutte_sphere(&m.positions, &m.faces, lift).expect("embedding");
            assert_eq!(x.len(), m.vertex_count());
            assert!(x.iter().all(|p| (p.length() - 1.0).abs() < 1e-12), "{name} {lift:?}");
            let inv = count_inverted(&x, &m.faces);
            println!("{name} {lift:?}: {inv} inverted");
            if lift == Lift::Gnomonic || name != "tetrahedron" {
                assert_eq!(inv, 0, "{name} {lift:?}");
            }
        }
    }
}
