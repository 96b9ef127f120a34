//! Shared checks of the cubecorr fuzz targets: every reader must return `Ok` or `Err` (never panic, hang or
//! allocate by a header count), and what it accepts must be self-consistent.

use cubecorr::mesh::io::{read_mesh, write_mesh, Format, ReadOptions};
use cubecorr::mesh::validate::analyze;
use cubecorr::TriMesh;

/// Output limits while fuzzing: small enough that no input can make the reader use much memory.
pub fn fuzz_options() -> ReadOptions {
    ReadOptions { max_vertices: 200_000, max_faces: 400_000, ..ReadOptions::default() }
}

/// Same bits, with every NaN treated as equal to every NaN.
fn same(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a.to_bits() == b.to_bits()
}

/// Reads `bytes` as `format` (`None`: sniffed) and checks the result:
/// - every face index is in range, the face list is non-empty, the limits hold;
/// - validation never panics, and a mesh it accepts has Euler characteristic 2 and one component;
/// - writing the mesh as PLY and OBJ and reading it back gives the same mesh (bit for bit).
pub fn check_read(bytes: &[u8], format: Option<Format>) {
    let opts = fuzz_options();
    let Ok(loaded) = read_mesh(bytes, format, &opts) else { return };
    let m = &loaded.mesh;
    let n = m.positions.len();
    assert!(n <= opts.max_vertices && m.faces.len() <= opts.max_faces);
    assert!(!m.faces.is_empty(), "accepted a file without faces");
    assert!(m.faces.iter().flatten().all(|&i| i < n), "face index out of range");
    check_mesh(m);
    for fmt in [Format::Ply, Format::Obj] {
        let bytes = write_mesh(m, fmt).expect("a read mesh is writable");
        let back = read_mesh(&bytes, Some(fmt), &ReadOptions { max_vertices: usize::MAX, max_faces: usize::MAX, ..opts.clone() })
            .expect("a written mesh reads back");
        let b = &back.mesh;
        // OBJ and PLY are never welded, so vertex order and count are exactly the file's.
        assert_eq!(b.faces, m.faces, "{fmt} round trip changed the faces");
        assert_eq!(b.positions.len(), n);
        for (p, q) in m.positions.iter().zip(&b.positions) {
            assert!(same(p.x, q.x) && same(p.y, q.y) && same(p.z, q.z), "{fmt} round trip changed {p} to {q}");
        }
    }
}

/// Validation invariants on any mesh (indices may be out of range, coordinates anything).
pub fn check_mesh(m: &TriMesh) {
    let r = analyze(m);
    let first = r.first_error();
    if first.is_none() {
        assert_eq!(r.euler_characteristic, 2);
        assert_eq!(r.components.len(), 1);
        assert!(r.boundary_loops.is_empty() && r.non_manifold_edges.is_empty());
        assert!(r.non_finite_vertices.is_empty() && r.degenerate_faces.is_empty());
        assert_eq!(r.genus, Some(0));
        assert_eq!(3 * r.faces, 2 * r.edges, "closed triangle mesh: 3F = 2E");
    }
    assert!(r.out_of_range.iter().all(|&(f, i)| f < m.faces.len() && i >= m.positions.len()));
    assert_eq!(r.boundary_loops.iter().sum::<usize>() <= 3 * m.faces.len(), true);
    // The kind of problem does not depend on the face order.
    let mut rev = m.clone();
    rev.faces.reverse();
    let first_rev = analyze(&rev).first_error();
    assert_eq!(
        first.as_ref().map(std::mem::discriminant),
        first_rev.as_ref().map(std::mem::discriminant),
        "face order changed the kind of error: {first:?} vs {first_rev:?}"
    );
}
