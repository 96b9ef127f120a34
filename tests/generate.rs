//! Generated shapes: validity at several resolutions, poses (connectivity, no flipped normals, no
//! self-intersection), determinism, sample sizes, remeshed variants and their ground truth.

use cubecorr::math::Vec3;
use cubecorr::mesh::generate::*;
use cubecorr::mesh::validate::{analyze, validate};
use cubecorr::TriMesh;

fn assert_valid(m: &TriMesh, what: &str) {
    let r = validate(m).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(r.genus, Some(0), "{what}");
    assert!(r.degenerate_faces.is_empty(), "{what}");
}

/// Smallest angle over all faces, degrees.
fn min_angle_deg(m: &TriMesh) -> f64 {
    let mut best = 180.0f64;
    for f in 0..m.faces.len() {
        let c = m.corners(f);
        for k in 0..3 {
            best = best.min((c[(k + 1) % 3] - c[k]).angle_between(c[(k + 2) % 3] - c[k]).to_degrees());
        }
    }
    best
}

/// Does the segment p-q cross triangle (a, b, c)? (Strict, via orientation signs.)
fn segment_hits_triangle(p: Vec3, q: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let vol = |w: Vec3, x: Vec3, y: Vec3, z: Vec3| (x - w).dot((y - w).cross(z - w));
    let (sp, sq) = (vol(a, b, c, p), vol(a, b, c, q));
    if sp * sq >= 0.0 {
        return false;
    }
    let (s1, s2, s3) = (vol(p, q, a, b), vol(p, q, b, c), vol(p, q, c, a));
    (s1 > 0.0 && s2 > 0.0 && s3 > 0.0) || (s1 < 0.0 && s2 < 0.0 && s3 < 0.0)
}

/// Number of pairs of faces without a shared vertex that intersect (uniform grid over face boxes).
fn self_intersections(m: &TriMesh) -> usize {
    let cell = 2.0 * m.mean_edge_length();
    let b = m.bounding_box().unwrap();
    let dims = ((b.max - b.min) / cell).floor().as_uvec3() + glam::UVec3::ONE;
    let idx = |p: Vec3| ((p - b.min) / cell).floor().as_uvec3().min(dims - glam::UVec3::ONE);
    let mut buckets: std::collections::BTreeMap<(u32, u32, u32), Vec<usize>> = Default::default();
    for f in 0..m.faces.len() {
        let c = m.corners(f);
        let (lo, hi) = (idx(c[0].min(c[1]).min(c[2])), idx(c[0].max(c[1]).max(c[2])));
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    buckets.entry((x, y, z)).or_default().push(f);
                }
            }
        }
    }
    let mut hits = std::collections::BTreeSet::new();
    for list in buckets.values() {
        for (i, &f) in list.iter().enumerate() {
            for &g in &list[i + 1..] {
                let (ff, gg) = (m.faces[f], m.faces[g]);
                if ff.iter().any(|v| gg.contains(v)) {
                    continue;
                }
                let (a, bb) = (m.corners(f), m.corners(g));
                let hit = (0..3).any(|k| segment_hits_triangle(a[k], a[(k + 1) % 3], bb[0], bb[1], bb[2]))
                    || (0..3).any(|k| segment_hits_triangle(bb[k], bb[(k + 1) % 3], a[0], a[1], a[2]));
                if hit {
                    hits.insert((f.min(g), f.max(g)));
                }
            }
        }
    }
    hits.len()
}

#[test]
fn icospheres_are_unit_and_valid() {
    for s in 0..4 {
        let m = icosphere(s);
        assert_eq!(m.positions.len(), 10 * 4usize.pow(s) + 2);
        assert_eq!(m.faces.len(), 20 * 4usize.pow(s));
        assert!(m.positions.iter().all(|p| (p.length() - 1.0).abs() < 1e-12));
        assert_valid(&m, "icosphere");
        // CCW outward: every face normal points away from the origin.
        for f in 0..m.faces.len() {
            let c = m.corners(f);
            assert!((c[1] - c[0]).cross(c[2] - c[0]).dot(c[0]) > 0.0);
        }
    }
}

#[test]
fn torus_and_double_torus_topology() {
    let r = analyze(&torus(1.0, 0.3, 30, 16));
    assert_eq!((r.euler_characteristic, r.genus), (0, Some(1)));
    assert!(r.inconsistent_orientation_edges.is_empty() && r.degenerate_faces.is_empty());
    // The torus encloses positive volume (outward orientation).
    let m = torus(1.0, 0.3, 30, 16);
    let vol: f64 = (0..m.faces.len()).map(|f| cubecorr::math::triple(m.corners(f)[0], m.corners(f)[1], m.corners(f)[2])).sum::<f64>() / 6.0;
    assert!(vol > 0.0);
    for res in [40, 64] {
        let r = analyze(&double_torus(res));
        assert_eq!((r.euler_characteristic, r.genus), (-2, Some(2)), "res {res}");
        assert!(r.inconsistent_orientation_edges.is_empty() && r.degenerate_faces.is_empty());
        assert_eq!(r.components.len(), 1);
    }
}

#[test]
fn creature_is_closed_genus_zero_at_several_resolutions() {
    let p = CreatureParams::default();
    for (res, lo, hi) in [(40, 800, 2500), (56, 1800, 4500), (72, 3000, 7000)] {
        let m = creature(&p, res);
        assert_valid(&m, &format!("creature {res}"));
        let n = m.positions.len();
        assert!((lo..=hi).contains(&n), "res {res}: {n} vertices");
        assert!(min_angle_deg(&m) > 1.0, "res {res}: min angle {}", min_angle_deg(&m));
        // It stands on the ground and is longer than tall (a quadruped, not a blob).
        let b = m.bounding_box().unwrap();
        let ext = b.max - b.min;
        assert!(b.min.y.abs() < 0.03 && ext.x > 1.3 * ext.y && ext.y > 2.5 * ext.z, "{ext:?}");
    }
}

#[test]
fn poses_keep_connectivity_and_do_not_flip_faces() {
    let p = CreatureParams::default();
    for res in [48, SAMPLE_RESOLUTION] {
        let rest = creature(&p, res);
        let n0 = rest.face_normals();
        let same = pose(&rest, &p, &Pose::rest());
        let dmax = rest.positions.iter().zip(&same.positions).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
        assert!(dmax < 1e-12, "rest pose moves vertices by {dmax}");
        for (name, ps) in [("walk", Pose::walk()), ("sit", Pose::sit())] {
            let m = pose(&rest, &p, &ps);
            assert_eq!(m.faces, rest.faces);
            assert_eq!(m.positions.len(), rest.positions.len());
            let n1 = m.face_normals();
            let worst = n0.iter().zip(&n1).map(|(a, b)| a.dot(*b)).fold(1.0, f64::min);
            assert!(worst > 0.0, "{name} at {res}: a face turned by more than 90 degrees (dot {worst})");
            assert_valid(&m, name);
            // Non-isometric enough to be interesting: some vertices move by a tenth of the body length.
            let moved = rest.positions.iter().zip(&m.positions).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
            assert!(moved > 0.1, "{name}: max displacement {moved}");
        }
    }
}

#[test]
fn preset_poses_do_not_self_intersect() {
    let p = CreatureParams::default();
    // The detector works: two interpenetrating spheres intersect.
    let mut two = icosphere(2);
    let n = two.positions.len();
    let shifted: Vec<Vec3> = two.positions.iter().map(|q| *q + Vec3::new(1.0, 0.1, 0.05)).collect();
    two.positions.extend(shifted);
    let more: Vec<[usize; 3]> = two.faces.iter().map(|f| f.map(|i| i + n)).collect();
    two.faces.extend(more);
    assert!(self_intersections(&two) > 0);
    let rest = creature(&p, 48);
    assert_eq!(self_intersections(&rest), 0, "rest");
    for (name, ps) in [("walk", Pose::walk()), ("sit", Pose::sit())] {
        assert_eq!(self_intersections(&pose(&rest, &p, &ps)), 0, "{name}");
    }
}

#[test]
fn generation_is_deterministic() {
    let p = CreatureParams::default();
    assert_eq!(creature(&p, 44), creature(&p, 44));
    assert_eq!(remeshed(&p, 44, 3), remeshed(&p, 44, 3));
    assert_ne!(remeshed(&p, 44, 3), remeshed(&p, 44, 4));
    assert_eq!(double_torus(32), double_torus(32));
    assert_eq!(sample_pair(), sample_pair());
}

#[test]
fn sample_pair_and_named_samples() {
    let (a, b) = sample_pair();
    assert_eq!(a.faces, b.faces);
    assert!((3000..=5000).contains(&a.positions.len()), "{} vertices", a.positions.len());
    assert_valid(&a, "sample a");
    assert_valid(&b, "sample b");
    for name in sample_names() {
        let m = sample(name).unwrap_or_else(|| panic!("{name}"));
        assert_valid(&m, name);
    }
    assert_eq!(sample("creature-walk").unwrap(), a);
    assert_eq!(sample("creature-sit").unwrap(), b);
    assert!(sample("no-such-shape").is_none());
}

#[test]
fn remeshed_variant_and_ground_truth() {
    let p = CreatureParams::default();
    let a = creature(&p, SAMPLE_RESOLUTION);
    let b = remeshed(&p, SAMPLE_REMESH.0, SAMPLE_REMESH.1);
    assert_valid(&b, "remeshed");
    assert_ne!(a.faces.len(), b.faces.len());
    let gt = ground_truth_by_rest_position(&a, &b);
    assert_eq!(gt.len(), b.positions.len());
    // Exact nearest vertex: agrees with brute force on a sample of vertices.
    for i in (0..b.positions.len()).step_by(37) {
        let q = b.positions[i];
        let d_gt = a.positions[gt[i]].distance(q);
        let d_bf = a.positions.iter().map(|x| x.distance(q)).fold(f64::INFINITY, f64::min);
        assert_eq!(d_gt, d_bf, "vertex {i}");
    }
    // Every vertex of b has its counterpart within one mean edge length of a (same surface, finer than
    // the edges).
    let h = a.mean_edge_length();
    let worst = (0..b.positions.len()).map(|i| b.positions[i].distance(a.positions[gt[i]])).fold(0.0, f64::max);
    assert!(worst < h, "worst rest distance {worst}, mean edge {h}");
    // Posing both keeps the counterparts close (the deformation is a smooth function of rest position).
    let (pa, pb) = (pose(&a, &p, &Pose::walk()), pose(&b, &p, &Pose::walk()));
    let worst = (0..b.positions.len()).map(|i| pb.positions[i].distance(pa.positions[gt[i]])).fold(0.0, f64::max);
    assert!(worst < 2.0 * h, "worst posed distance {worst}, mean edge {h}");
}
