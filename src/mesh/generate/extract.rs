//! Isosurface extraction by marching tetrahedra, short-edge collapse and tangential relaxation.
//!
//! Marching tetrahedra on the Kuhn (Freudenthal) subdivision of a cubic grid gives a closed, edge- and
//! vertex-manifold, consistently oriented surface whenever no grid value is exactly zero and the field is
//! positive on the grid boundary: it is the zero set of a piecewise-linear function on a simplicial
//! complex. Triangle orientation is decided combinatorially from the sign of each tetrahedron's volume, so
//! neighbouring tetrahedra always agree. The edge collapse keeps the topology (link condition, no valence
//! below 4) and the relaxation only moves vertices, both refusing moves that turn a face by more than a
//! bounded angle.

use super::sdf;
use crate::math::{triple, Real, Vec3};
use crate::mesh::TriMesh;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// A scalar field, negative inside.
pub(crate) type Field<'a> = &'a dyn Fn(Vec3) -> Real;

/// Grid geometry of an extraction.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grid {
    /// Position of node (0, 0, 0).
    pub origin: Vec3,
    /// Cell size.
    pub h: Real,
    /// Cells along x, y, z.
    pub n: [usize; 3],
}

impl Grid {
    /// A grid covering `[lo, hi]` with `resolution` cells along the longest axis, a margin of two cells, and
    /// the origin shifted by `-offset * h` (`offset` components in [0, 1)).
    pub fn covering(lo: Vec3, hi: Vec3, resolution: usize, offset: Vec3) -> Grid {
        let ext = hi - lo;
        let longest = ext.max_element().max(1e-9);
        let res = resolution.max(4);
        let h = longest / res as Real;
        let origin = lo - Vec3::splat(2.0 * h) - offset * h;
        let n = [
            (ext.x / h).ceil() as usize + 5,
            (ext.y / h).ceil() as usize + 5,
            (ext.z / h).ceil() as usize + 5,
        ];
        Grid { origin, h, n }
    }
}

/// The 6 Kuhn tetrahedra of a unit cube, as corner numbers (bit 0 = +x, bit 1 = +y, bit 2 = +z).
const KUHN: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Zero set of `f` on `grid` by marching tetrahedra. Edge crossings are clamped to [0.02, 0.98] of the
/// edge so that no two vertices coincide; exact zeros count as outside (a tiny positive value).
pub(crate) fn marching_tetrahedra(f: Field, grid: &Grid) -> TriMesh {
    let [nx, ny, nz] = grid.n;
    let (sx, sy) = (nx + 1, (nx + 1) * (ny + 1));
    let node_pos = |i: usize, j: usize, k: usize| grid.origin + Vec3::new(i as Real, j as Real, k as Real) * grid.h;
    let mut vals = vec![0.0; (nx + 1) * (ny + 1) * (nz + 1)];
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                let mut v = f(node_pos(i, j, k));
                if v == 0.0 || !v.is_finite() {
                    v = 1e-12 * grid.h;
                }
                vals[i + sx * j + sy * k] = v;
            }
        }
    }
    let mut positions: Vec<Vec3> = Vec::new();
    let mut faces: Vec<[usize; 3]> = Vec::new();
    let mut edge_vertex: HashMap<(usize, usize), usize> = HashMap::new();
    let pos_of = |id: usize| {
        let k = id / sy;
        let j = (id % sy) / sx;
        let i = id % sx;
        node_pos(i, j, k)
    };
    let mut vertex_on = |a: usize, b: usize, positions: &mut Vec<Vec3>| -> usize {
        // a inside (negative), b outside.
        let key = (a.min(b), a.max(b));
        *edge_vertex.entry(key).or_insert_with(|| {
            let (fa, fb) = (vals[a], vals[b]);
            let t = (fa / (fa - fb)).clamp(0.02, 0.98);
            positions.push(pos_of(a).lerp(pos_of(b), t));
            positions.len() - 1
        })
    };
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let base = i + sx * j + sy * k;
                let corner = |c: usize| base + (c & 1) + sx * ((c >> 1) & 1) + sy * ((c >> 2) & 1);
                let ids: [usize; 8] = std::array::from_fn(corner);
                let neg = ids.iter().filter(|&&id| vals[id] < 0.0).count();
                if neg == 0 || neg == 8 {
                    continue;
                }
                for tet in KUHN {
                    let t: [usize; 4] = tet.map(|c| ids[c]);
                    let ins: Vec<usize> = t.iter().copied().filter(|&id| vals[id] < 0.0).collect();
                    let outs: Vec<usize> = t.iter().copied().filter(|&id| vals[id] >= 0.0).collect();
                    match ins.len() {
                        1 => {
                            let v = ins[0];
                            let pv = pos_of(v);
                            let d = triple(pos_of(outs[0]) - pv, pos_of(outs[1]) - pv, pos_of(outs[2]) - pv);
                            let p: [usize; 3] = std::array::from_fn(|m| vertex_on(v, outs[m], &mut positions));
                            faces.push(if d > 0.0 { p } else { [p[0], p[2], p[1]] });
                        }
                        3 => {
                            let v = outs[0];
                            let pv = pos_of(v);
                            let d = triple(pos_of(ins[0]) - pv, pos_of(ins[1]) - pv, pos_of(ins[2]) - pv);
                            let q: [usize; 3] = std::array::from_fn(|m| vertex_on(ins[m], v, &mut positions));
                            faces.push(if d > 0.0 { [q[0], q[2], q[1]] } else { q });
                        }
                        2 => {
                            let (a, b, c, d) = (ins[0], ins[1], outs[0], outs[1]);
                            let pa = pos_of(a);
                            let vol = triple(pos_of(b) - pa, pos_of(c) - pa, pos_of(d) - pa);
                            let ac = vertex_on(a, c, &mut positions);
                            let ad = vertex_on(a, d, &mut positions);
                            let bd = vertex_on(b, d, &mut positions);
                            let bc = vertex_on(b, c, &mut positions);
                            let q = if vol > 0.0 { [ac, ad, bd, bc] } else { [ac, bc, bd, ad] };
                            let d02 = positions[q[0]].distance_squared(positions[q[2]]);
                            let d13 = positions[q[1]].distance_squared(positions[q[3]]);
                            if d02 <= d13 {
                                faces.push([q[0], q[1], q[2]]);
                                faces.push([q[0], q[2], q[3]]);
                            } else {
                                faces.push([q[1], q[2], q[3]]);
                                faces.push([q[1], q[3], q[0]]);
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    TriMesh { positions, faces }
}

/// Per-vertex lists of incident faces.
fn vertex_faces(nv: usize, faces: &[[usize; 3]]) -> Vec<Vec<usize>> {
    let mut vf = vec![Vec::new(); nv];
    for (f, face) in faces.iter().enumerate() {
        for &v in face {
            vf[v].push(f);
        }
    }
    vf
}

fn face_cross(p: &[Vec3], f: [usize; 3]) -> Vec3 {
    (p[f[1]] - p[f[0]]).cross(p[f[2]] - p[f[0]])
}

/// Minimum cosine between a face normal before and after a move for the move to be accepted.
const MIN_TURN_COS: Real = 0.3;

/// Collapses edges shorter than `min_len` (shortest first) to their midpoint projected onto `f`'s zero
/// set, keeping the topology: the two endpoints must share exactly two neighbours, those must keep valence
/// at least 4, the merged vertex must get valence at least 4, and no surviving face may turn by more than
/// ~72 degrees or become (near) zero area. Output is compacted with vertex and face order preserved.
pub(crate) fn collapse_short_edges(mesh: &TriMesh, f: Field, min_len: Real, eps: Real) -> TriMesh {
    let nv = mesh.positions.len();
    let mut p = mesh.positions.clone();
    let mut faces = mesh.faces.clone();
    let mut face_alive = vec![true; faces.len()];
    let mut vert_alive = vec![true; nv];
    let mut vf = vertex_faces(nv, &faces);
    let key = |l: Real| l.to_bits();
    let mut heap: BinaryHeap<Reverse<(u64, usize, usize)>> = BinaryHeap::new();
    for face in &faces {
        for k in 0..3 {
            let (a, b) = (face[k], face[(k + 1) % 3]);
            if a < b {
                let l = p[a].distance(p[b]);
                if l < min_len {
                    heap.push(Reverse((key(l), a, b)));
                }
            }
        }
    }
    let neighbours = |v: usize, vf: &Vec<Vec<usize>>, faces: &Vec<[usize; 3]>, face_alive: &Vec<bool>| {
        let mut n: Vec<usize> = Vec::new();
        for &fi in &vf[v] {
            if face_alive[fi] {
                for &w in &faces[fi] {
                    if w != v {
                        n.push(w);
                    }
                }
            }
        }
        n.sort_unstable();
        n.dedup();
        n
    };
    while let Some(Reverse((lk, u, v))) = heap.pop() {
        if !vert_alive[u] || !vert_alive[v] {
            continue;
        }
        let l = p[u].distance(p[v]);
        if l >= min_len {
            continue;
        }
        if key(l) != lk {
            heap.push(Reverse((key(l), u, v)));
            continue;
        }
        let nu = neighbours(u, &vf, &faces, &face_alive);
        if nu.binary_search(&v).is_err() {
            continue; // edge no longer exists
        }
        let nvv = neighbours(v, &vf, &faces, &face_alive);
        let common: Vec<usize> = nu.iter().copied().filter(|w| nvv.binary_search(w).is_ok()).collect();
        if common.len() != 2 {
            continue;
        }
        if common.iter().any(|&w| neighbours(w, &vf, &faces, &face_alive).len() <= 3) {
            continue;
        }
        if nu.len() + nvv.len() < 8 {
            continue; // the merged vertex would have valence < 4
        }
        let m = sdf::project(f, 0.5 * (p[u] + p[v]), eps, l, 3);
        // Check the faces that survive.
        let mut ok = true;
        for &w in &[u, v] {
            for &fi in &vf[w] {
                if !face_alive[fi] || (faces[fi].contains(&u) && faces[fi].contains(&v)) {
                    continue;
                }
                let old = face_cross(&p, faces[fi]);
                let mut q = [p[faces[fi][0]], p[faces[fi][1]], p[faces[fi][2]]];
                for c in 0..3 {
                    if faces[fi][c] == u || faces[fi][c] == v {
                        q[c] = m;
                    }
                }
                let new = (q[1] - q[0]).cross(q[2] - q[0]);
                if new.dot(old) <= MIN_TURN_COS * new.length() * old.length() || new.length() < 1e-6 * l * l {
                    ok = false;
                    break;
                }
            }
            if !ok {
                break;
            }
        }
        if !ok {
            continue;
        }
        // Apply: kill the two faces on the edge, move v's faces to u.
        let vfaces = std::mem::take(&mut vf[v]);
        for fi in vfaces {
            if !face_alive[fi] {
                continue;
            }
            if faces[fi].contains(&u) {
                face_alive[fi] = false;
                continue;
            }
            for c in 0..3 {
                if faces[fi][c] == v {
                    faces[fi][c] = u;
                }
            }
            vf[u].push(fi);
        }
        vf[u].retain(|&fi| face_alive[fi]);
        vert_alive[v] = false;
        p[u] = m;
        for w in neighbours(u, &vf, &faces, &face_alive) {
            let lw = p[u].distance(p[w]);
            if lw < min_len {
                heap.push(Reverse((key(lw), u.min(w), u.max(w))));
            }
        }
    }
    // Compact.
    let mut remap = vec![usize::MAX; nv];
    let mut positions = Vec::new();
    for i in 0..nv {
        if vert_alive[i] {
            remap[i] = positions.len();
            positions.push(p[i]);
        }
    }
    let faces = faces
        .iter()
        .zip(&face_alive)
        .filter(|(_, &a)| a)
        .map(|(fc, _)| fc.map(|i| remap[i]))
        .collect();
    TriMesh { positions, faces }
}

/// Tangential relaxation: `iterations` Gauss-Seidel sweeps moving each vertex by `step` towards the
/// centroid of its neighbours, within the tangent plane (normal = gradient of `f`), then back onto the zero
/// set of `f`. A move is refused if it turns an incident face by more than ~72 degrees or shrinks it to
/// (near) zero area. Connectivity is unchanged.
pub(crate) fn relax(mesh: &mut TriMesh, f: Field, iterations: usize, step: Real, eps: Real) {
    let nv = mesh.positions.len();
    let vf = vertex_faces(nv, &mesh.faces);
    let mut nbrs: Vec<Vec<usize>> = vec![Vec::new(); nv];
    for face in &mesh.faces {
        for k in 0..3 {
            nbrs[face[k]].push(face[(k + 1) % 3]);
            nbrs[face[k]].push(face[(k + 2) % 3]);
        }
    }
    for n in nbrs.iter_mut() {
        n.sort_unstable();
        n.dedup();
    }
    let p = &mut mesh.positions;
    for _ in 0..iterations {
        for v in 0..nv {
            if nbrs[v].is_empty() {
                continue;
            }
            let c = nbrs[v].iter().map(|&w| p[w]).sum::<Vec3>() / nbrs[v].len() as Real;
            let n = sdf::gradient(f, p[v], eps).normalize_or_zero();
            let mut d = c - p[v];
            d -= n * d.dot(n);
            let scale = nbrs[v].iter().map(|&w| p[w].distance(p[v])).fold(0.0, Real::max);
            let target = sdf::project(f, p[v] + d * step, eps, scale, 2);
            let old_pos = p[v];
            let mut ok = target.is_finite();
            if ok {
                for &fi in &vf[v] {
                    let face = mesh.faces[fi];
                    let old = face_cross(p, face);
                    p[v] = target;
                    let new = face_cross(p, face);
                    p[v] = old_pos;
                    if new.dot(old) <= MIN_TURN_COS * new.length() * old.length()
                        || new.length() < 1e-3 * old.length()
                    {
                        ok = false;
                        break;
                    }
                }
            }
            if ok {
                p[v] = target;
            }
        }
    }
}
