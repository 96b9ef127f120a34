//! Validation on deliberately broken meshes: each case asserts the error variant and the indices.

use cubecorr::math::Vec3;
use cubecorr::mesh::generate::{double_torus, icosphere, torus};
use cubecorr::mesh::validate::{analyze, validate};
use cubecorr::{Error, MeshError, TriMesh};

fn err(m: &TriMesh) -> MeshError {
    match validate(m) {
        Err(Error::Mesh(e)) => e,
        other => panic!("expected a mesh error, got {other:?}"),
    }
}

fn tetrahedron() -> TriMesh {
    TriMesh::new(
        vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.0, 1.0)],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
}

/// Disjoint union of two meshes (b's indices shifted).
fn union(a: &TriMesh, b: &TriMesh) -> TriMesh {
    let n = a.positions.len();
    let mut m = a.clone();
    m.positions.extend_from_slice(&b.positions);
    m.faces.extend(b.faces.iter().map(|f| f.map(|i| i + n)));
    m
}

/// Removes the given faces and the vertices no longer used, renumbering the rest in order.
fn remove_faces(m: &TriMesh, remove: &[usize]) -> TriMesh {
    let faces: Vec<[usize; 3]> =
        m.faces.iter().enumerate().filter(|(f, _)| !remove.contains(f)).map(|(_, f)| *f).collect();
    let mut used = vec![false; m.positions.len()];
    faces.iter().flatten().for_each(|&i| used[i] = true);
    let mut remap = vec![usize::MAX; m.positions.len()];
    let mut positions = Vec::new();
    for i in 0..m.positions.len() {
        if used[i] {
            remap[i] = positions.len();
            positions.push(m.positions[i]);
        }
    }
    TriMesh::new(positions, faces.iter().map(|f| f.map(|i| remap[i])).collect())
}

fn fan(m: &TriMesh, v: usize) -> Vec<usize> {
    (0..m.faces.len()).filter(|&f| m.faces[f].contains(&v)).collect()
}

#[test]
fn tetrahedron_is_valid_genus_zero() {
    let r = validate(&tetrahedron()).expect("tetrahedron is valid");
    assert_eq!((r.vertices, r.faces, r.edges), (4, 4, 6));
    assert_eq!(r.euler_characteristic, 2);
    assert_eq!(r.genus, Some(0));
    assert_eq!(r.components, vec![4]);
    assert!(r.is_closed_genus_zero());
    assert!((r.area - (1.5 + 0.75f64.sqrt())).abs() < 1e-12);
    let b = r.bounding_box.unwrap();
    assert_eq!((b.min, b.max), (Vec3::ZERO, Vec3::ONE));
}

#[test]
fn icosphere_is_valid() {
    let r = validate(&icosphere(2)).expect("icosphere is valid");
    assert_eq!(r.genus, Some(0));
    assert!(r.boundary_loops.is_empty() && r.inconsistent_orientation_edges.is_empty());
}

#[test]
fn empty_meshes() {
    assert_eq!(err(&TriMesh::default()), MeshError::Empty { vertices: 0, faces: 0 });
    let m = TriMesh::new(vec![Vec3::ZERO; 3], vec![]);
    assert_eq!(err(&m), MeshError::Empty { vertices: 3, faces: 0 });
}

#[test]
fn non_manifold_edge() {
    let mut m = icosphere(1);
    let [a, b, _] = m.faces[7];
    m.positions.push(Vec3::new(3.0, 0.0, 0.0));
    let n = m.positions.len() - 1;
    m.faces.push([a, b, n]);
    assert_eq!(err(&m), MeshError::NonManifoldEdge { a: a.min(b), b: a.max(b), faces: 3, count: 1 });
    let r = analyze(&m);
    assert_eq!(r.non_manifold_edges, vec![(a.min(b), a.max(b))]);
}

#[test]
fn non_manifold_vertex_two_spheres_touching() {
    let a = icosphere(1);
    let mut b = icosphere(1);
    // Translate b so that its vertex 3 lands on a's vertex 0, then glue the two vertices.
    let shift = a.positions[0] - b.positions[3];
    b.positions.iter_mut().for_each(|p| *p += shift);
    let mut m = union(&a, &b);
    let glued = a.positions.len() + 3;
    for f in m.faces.iter_mut() {
        for i in f.iter_mut() {
            if *i == glued {
                *i = 0;
            }
        }
    }
    // The now unused copy is removed so that only the vertex problem remains.
    let m = remove_faces(&m, &[]);
    assert_eq!(err(&m), MeshError::NonManifoldVertex { vertex: 0, fans: 2, count: 1 });
    let r = analyze(&m);
    assert_eq!(r.components, vec![80, 80], "edge-connected components");
    assert_eq!(r.genus, None);
}

#[test]
fn open_mesh_loops() {
    let s = icosphere(2);
    // Holes: the fan of vertex 0 (valence 5), the fan of a valence-6 vertex far away, and one face far
    // from both.
    let p0 = s.positions[0];
    let far6 = (12..s.positions.len())
        .find(|&v| (s.positions[v] - p0).length() > 1.9)
        .expect("a vertex near the antipode");
    let p6 = s.positions[far6];
    let lone = (0..s.faces.len())
        .find(|&f| s.corners(f).iter().all(|c| (*c - p0).length() > 1.2 && (*c - p6).length() > 1.2))
        .unwrap();
    let mut remove = fan(&s, 0);
    assert_eq!(remove.len(), 5);
    let f6 = fan(&s, far6);
    assert_eq!(f6.len(), 6);
    remove.extend(f6);
    remove.push(lone);
    let m = remove_faces(&s, &remove);
    assert_eq!(err(&m), MeshError::Open { loops: vec![6, 5, 3] });
    assert_eq!(err(&m).to_string(), "open mesh: 3 boundary loops (lengths in edges: 6, 5, 3)");
    let r = analyze(&m);
    assert_eq!(r.euler_characteristic, -1);
    assert_eq!(r.genus, None);
}

#[test]
fn two_components() {
    let mut b = icosphere(0);
    b.positions.iter_mut().for_each(|p| *p += Vec3::new(5.0, 0.0, 0.0));
    let m = union(&icosphere(1), &b);
    assert_eq!(err(&m), MeshError::Components { count: 2, sizes: vec![80, 20] });
}

#[test]
fn torus_has_genus_one() {
    let m = torus(1.0, 0.4, 24, 12);
    assert_eq!(err(&m), MeshError::NotGenusZero { chi: 0, genus: 1 });
    let r = analyze(&m);
    assert_eq!(r.genus, Some(1));
    assert!(r.inconsistent_orientation_edges.is_empty());
}

#[test]
fn double_torus_has_genus_two() {
    let m = double_torus(40);
    assert_eq!(err(&m), MeshError::NotGenusZero { chi: -2, genus: 2 });
    assert_eq!(err(&m).to_string(), "not genus zero: chi = -2, 2 handles");
    assert_eq!(analyze(&m).genus, Some(2));
}

#[test]
fn duplicate_faces() {
    let mut m = icosphere(1);
    let f = m.faces[5];
    m.faces.push(f);
    assert_eq!(err(&m), MeshError::DuplicateFace { first: 5, second: 80 });
    // Reversed orientation is a duplicate too.
    let mut m = icosphere(1);
    let [a, b, c] = m.faces[9];
    m.faces.push([a, c, b]);
    assert_eq!(err(&m), MeshError::DuplicateFace { first: 9, second: 80 });
}

#[test]
fn degenerate_faces() {
    // Repeated index.
    let mut m = icosphere(1);
    m.faces.push([0, 0, 1]);
    assert_eq!(err(&m), MeshError::DegenerateFace { face: 80, count: 1 });
    // Zero area: a vertex moved onto the midpoint of the opposite edge of one of its faces.
    let mut m = icosphere(1);
    let [a, b, c] = m.faces[12];
    m.positions[c] = 0.5 * (m.positions[a] + m.positions[b]);
    let r = analyze(&m);
    assert!(r.degenerate_faces.contains(&12), "{:?}", r.degenerate_faces);
    match err(&m) {
        MeshError::DegenerateFace { face, count } => {
            assert_eq!(face, r.degenerate_faces[0]);
            assert_eq!(count, r.degenerate_faces.len());
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn all_vertices_collinear() {
    let mut m = tetrahedron();
    for (i, p) in m.positions.iter_mut().enumerate() {
        *p = Vec3::new(i as f64, 2.0 * i as f64, 0.0);
    }
    assert_eq!(err(&m), MeshError::DegenerateFace { face: 0, count: 4 });
}

#[test]
fn non_finite_coordinates() {
    let mut m = icosphere(1);
    m.positions[3].x = f64::NAN;
    m.positions[17].z = f64::INFINITY;
    assert_eq!(err(&m), MeshError::NonFinite { vertex: 3 });
    assert_eq!(analyze(&m).non_finite_vertices, vec![3, 17]);
}

#[test]
fn index_out_of_range() {
    let mut m = icosphere(1);
    let nv = m.positions.len();
    m.faces[7][1] = nv + 5;
    m.faces[9][2] = usize::MAX;
    assert_eq!(err(&m), MeshError::IndexOutOfRange { face: 7, index: nv + 5, vertex_count: nv });
    assert_eq!(analyze(&m).out_of_range, vec![(7, nv + 5), (9, usize::MAX)]);
}

#[test]
fn flipped_face() {
    let mut m = icosphere(1);
    m.faces[10].swap(0, 1);
    let [a, b, c] = m.faces[10];
    let e = err(&m);
    let MeshError::InconsistentOrientation { a: x, b: y } = e else { panic!("{e:?}") };
    assert!([a, b, c].contains(&x) && [a, b, c].contains(&y));
    let mut edges = analyze(&m).inconsistent_orientation_edges;
    edges.sort();
    let mut want = vec![(a.min(b), a.max(b)), (b.min(c), b.max(c)), (a.min(c), a.max(c))];
    want.sort();
    assert_eq!(edges, want);
}

#[test]
fn unreferenced_vertex() {
    let mut m = icosphere(1);
    m.positions.push(Vec3::new(0.0, 0.0, 9.0));
    m.positions.push(Vec3::new(0.0, 0.0, 8.0));
    assert_eq!(err(&m), MeshError::UnreferencedVertices { first: 42, count: 2 });
}

#[test]
fn report_serialises_to_json() {
    let r = analyze(&tetrahedron());
    let s = serde_json::to_string(&r).unwrap();
    assert!(s.contains("\"bounding_box\":{\"min\":[0.0,0.0,0.0],\"max\":[1.0,1.0,1.0]}"), "{s}");
    assert!(s.contains("\"genus\":0"));
}

#[test]
fn analyze_never_panics_on_garbage() {
    let mut s: u64 = 12345;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    for _ in 0..200 {
        let nv = (next() % 12) as usize;
        let nf = (next() % 20) as usize;
        let positions = (0..nv)
            .map(|_| match next() % 10 {
                0 => Vec3::new(f64::NAN, 0.0, 0.0),
                1 => Vec3::splat(f64::INFINITY),
                _ => Vec3::new((next() % 5) as f64, (next() % 5) as f64, (next() % 5) as f64),
            })
            .collect();
        let faces = (0..nf).map(|_| [0; 3].map(|_: usize| (next() % (nv as u64 + 2)) as usize)).collect();
        let m = TriMesh::new(positions, faces);
        let r = analyze(&m);
        let _ = r.first_error();
        let _ = serde_json::to_string(&r);
    }
}
