//! MeshLocator against brute force (seeded random queries): near, far, on vertices, on edges, degenerate faces.

use cubecorr::math::Vec3;
use cubecorr::nearest_point::{MeshLocator, SurfacePoint};

struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
    fn vec(&mut self, s: f64) -> Vec3 {
        Vec3::new(self.range(-s, s), self.range(-s, s), self.range(-s, s))
    }
}

/// Icosphere with `n` subdivisions (unit sphere), CCW outward.
fn icosphere(n: usize) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let m = cubecorr::mesh::generate::icosphere(n as u32);
    (m.positions, m.faces)
}

/// Independent brute-force distance from p to triangle (a, b, c): plane projection if inside, else edges.
fn brute_tri_dist(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let seg = |u: Vec3, v: Vec3| {
        let d = v - u;
        let l2 = d.length_squared();
        let t = if l2 > 0.0 { ((p - u).dot(d) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (u + t * d)).length()
    };
    let mut best = seg(a, b).min(seg(b, c)).min(seg(c, a));
    let n = (b - a).cross(c - a);
    let n2 = n.length_squared();
    if n2 > 1e-20 * (b - a).length_squared() * (c - a).length_squared() && n2 > 0.0 {
        let q = p - n * ((p - a).dot(n) / n2);
        let w0 = (b - q).cross(c - q).dot(n);
        let w1 = (c - q).cross(a - q).dot(n);
        let w2 = (a - q).cross(b - q).dot(n);
        if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
            best = best.min((p - q).length());
        }
    }
    best
}

fn brute(p: Vec3, pos: &[Vec3], faces: &[[usize; 3]]) -> f64 {
    faces
        .iter()
        .map(|&[a, b, c]| brute_tri_dist(p, pos[a], pos[b], pos[c]))
        .fold(f64::INFINITY, f64::min)
}

fn check_sp(loc: &MeshLocator, sp: SurfacePoint, p: Vec3, pos: &[Vec3], faces: &[[usize; 3]], what: &str) {
    assert!(sp.face < faces.len());
    let s: f64 = sp.bary.iter().sum();
    assert!(sp.bary.iter().all(|&w| w >= 0.0), "{what}: negative weight {:?}", sp.bary);
    assert!((s - 1.0).abs() < 1e-12, "{what}: weights sum {s}");
    let q = loc.point(sp);
    let d = (p - q).length();
    let bd = brute(p, pos, faces);
    // Tolerance: 1e-12 relative to the mesh scale (about 1) plus the distance.
    assert!((d - bd).abs() <= 1e-12 * (1.0 + bd), "{what}: locator {d} vs brute force {bd} at {p:?}");
}

fn bumpy(pos: &[Vec3]) -> Vec<Vec3> {
    pos.iter()
        .map(|&p| p * (1.0 + 0.2 * (3.0 * p.x).sin() * (2.0 * p.y + 1.0).cos() + 0.1 * (5.0 * p.z).sin()))
        .collect()
}

#[test]
fn random_points_match_brute_force() {
    let (sphere, faces) = icosphere(3); // 1280 faces
    let mut rng = Rng(7);
    for (name, pos) in [("sphere", sphere.clone()), ("bumpy", bumpy(&sphere))] {
        let loc = MeshLocator::new(&pos, &faces);
        for i in 0..600 {
            // Near the surface, inside, and far away (up to 100 units).
            let scale = match i % 3 {
                0 => 1.2,
                1 => 0.3,
                _ => 100.0,
            };
            let p = rng.vec(scale);
            let (sp, dist) = loc.nearest_point_and_distance(p);
            check_sp(&loc, sp, p, &pos, &faces, name);
            assert!((dist - (p - loc.point(sp)).length()).abs() < 1e-12 * (1.0 + dist));
            let v = loc.nearest_vertex(p);
            let dv = (pos[v] - p).length();
            let bv = pos.iter().map(|q| (*q - p).length()).fold(f64::INFINITY, f64::min);
            assert!((dv - bv).abs() <= 1e-14 * (1.0 + bv), "{name}: vertex {dv} vs {bv}");
        }
    }
}

#[test]
fn on_vertices_and_edges() {
    let (sphere, faces) = icosphere(3);
    let pos = bumpy(&sphere);
    let loc = MeshLocator::new(&pos, &faces);
    let mut rng = Rng(11);
    for (vi, p) in pos.iter().enumerate().step_by(7) {
        assert_eq!(loc.nearest_vertex(*p), vi);
        let sp = loc.nearest_point(*p);
        assert!((loc.point(sp) - *p).length() < 1e-12, "vertex {vi}");
    }
    for f in faces.iter().step_by(5) {
        for k in 0..3 {
            let (a, b) = (pos[f[k]], pos[f[(k + 1) % 3]]);
            let t = rng.uniform();
            let p = a + t * (b - a);
            let sp = loc.nearest_point(p);
            assert!((loc.point(sp) - p).length() < 1e-12, "edge point");
            check_sp(&loc, sp, p, &pos, &faces, "edge");
        }
    }
}

#[test]
fn degenerate_triangles_and_soup() {
    let mut rng = Rng(3);
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for _ in 0..200 {
        let a = rng.vec(1.0);
        let b = a + rng.vec(0.2);
        let c = a + rng.vec(0.2);
        let n = pos.len();
        pos.extend_from_slice(&[a, b, c]);
        faces.push([n, n + 1, n + 2]);
    }
    // Degenerate: a point triangle, a collinear one, a repeated-vertex one, a sliver.
    let n = pos.len();
    let q = Vec3::new(2.0, 0.0, 0.0);
    pos.extend_from_slice(&[q, q, q]);
    faces.push([n, n + 1, n + 2]);
    let n = pos.len();
    pos.extend_from_slice(&[Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.0, 2.5, 0.0), Vec3::new(0.0, 3.0, 0.0)]);
    faces.push([n, n + 2, n + 1]);
    let n = pos.len();
    pos.extend_from_slice(&[Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.5, 0.0, 2.0)]);
    faces.push([n, n + 1, n]);
    let n = pos.len();
    pos.extend_from_slice(&[Vec3::new(-2.0, 0.0, 0.0), Vec3::new(-3.0, 0.0, 0.0), Vec3::new(-2.5, 1e-9, 0.0)]);
    faces.push([n, n + 1, n + 2]);
    let loc = MeshLocator::new(&pos, &faces);
    for i in 0..1500 {
        let p = if i % 2 == 0 { rng.vec(3.5) } else { rng.vec(50.0) };
        let sp = loc.nearest_point(p);
        check_sp(&loc, sp, p, &pos, &faces, "soup");
    }
    // Points right next to the degenerate faces.
    for p in [q + Vec3::splat(0.01), Vec3::new(0.1, 2.7, 0.0), Vec3::new(0.3, 0.1, 2.0), Vec3::new(-2.5, 0.5, 0.1)] {
        check_sp(&loc, loc.nearest_point(p), p, &pos, &faces, "degenerate");
    }
}

#[test]
fn interpolation_and_errors() {
    let (pos, faces) = icosphere(2);
    let loc = MeshLocator::new(&pos, &faces);
    // A linear function is reproduced exactly by barycentric interpolation on the planar triangles.
    let vals: Vec<f64> = pos.iter().map(|p| 1.0 + 2.0 * p.x - p.y + 0.5 * p.z).collect();
    let vecs: Vec<Vec3> = pos.clone();
    let mut rng = Rng(5);
    for _ in 0..200 {
        let p = rng.vec(1.5);
        let sp = loc.nearest_point(p);
        let q = loc.point(sp);
        let lin = 1.0 + 2.0 * q.x - q.y + 0.5 * q.z;
        assert!((loc.interpolate(sp, &vals) - lin).abs() < 1e-12);
        assert!((loc.interpolate_vec3(sp, &vecs) - q).length() < 1e-12);
        let ch = loc.interpolate_channels(sp, &[&vals, &vals]);
        assert_eq!(ch.len(), 2);
        assert!((ch[1] - lin).abs() < 1e-12);
    }
    assert!(MeshLocator::try_new(&pos, &[]).is_err());
    assert!(MeshLocator::try_new(&pos, &[[0, 1, pos.len()]]).is_err());
    assert!(MeshLocator::try_new(&[Vec3::new(f64::NAN, 0.0, 0.0), Vec3::X, Vec3::Y], &[[0, 1, 2]]).is_err());
    let sp = loc.nearest_point(Vec3::new(f64::NAN, 0.0, 0.0));
    assert!(sp.face < faces.len());
}
