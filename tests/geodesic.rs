//! Accuracy of the heat-method geodesics against analytic distances.
//!
//! - unit icospheres (subdivision levels 3, 4, 5: 642, 2562, 10242 vertices) against the great-circle
//!   distance `acos(a . b)`;
//! - a flat, irregular (jittered) 41 x 41 patch against the Euclidean distance, source at the centre;
//! - a flat strip of obtuse (126.9 deg) triangles, 80 edge lengths across, against the Euclidean distance (the
//!   case the intrinsic Delaunay triangulation is for);
//! - fast marching and Dijkstra as references, symmetry `d(a, b) ~ d(b, a)`.
//!
//! Run with `cargo test --test geodesic -- --nocapture` to see the measured error figures.


use cubecorr::eval::{dijkstra_distances, fast_marching_distances, HeatGeodesics, HeatOptions};
use cubecorr::math::Vec3;
use cubecorr::nearest_point::SurfacePoint;
use cubecorr::TriMesh;

/// Unit icosphere: icosahedron with `level` loop-free midpoint subdivisions, projected to the sphere.
fn icosphere(level: usize) -> TriMesh {
    cubecorr::mesh::generate::icosphere(level as u32)
}

/// Flat n x n patch on [0, 1]^2, interior vertices jittered by up to 0.3 h (seeded), alternating diagonals.
fn jittered_patch(n: usize) -> TriMesh {
    let h = 1.0 / n as f64;
    let mut state = 0x1234_5678_u64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (mut x, mut y) = (i as f64 * h, j as f64 * h);
            if i > 0 && i < n && j > 0 && j < n {
                x += 0.6 * h * rnd();
                y += 0.6 * h * rnd();
            }
            positions.push(Vec3::new(x, y, 0.0));
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut faces = Vec::new();
    for j in 0..n {
        for i in 0..n {
            if (i + j) % 2 == 0 {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                faces.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                faces.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    TriMesh::new(positions, faces)
}

/// (mean relative error over vertices with exact > 0, max relative error over vertices with exact > min_d).
fn relative_errors(d: &[f64], exact: &[f64], min_d: f64) -> (f64, f64) {
    let mut sum = 0.0;
    let mut count = 0usize;
    let mut max = 0.0f64;
    for (a, e) in d.iter().zip(exact) {
        if *e > 1e-12 {
            let r = (a - e).abs() / e;
            sum += r;
            count += 1;
            if *e > min_d {
                max = max.max(r);
            }
        }
    }
    (sum / count as f64, max)
}

fn great_circle(mesh: &TriMesh, s: usize) -> Vec<f64> {
    let ps = mesh.positions[s];
    mesh.positions.iter().map(|p| p.dot(ps).clamp(-1.0, 1.0).acos()).collect()
}

#[test]
fn heat_method_on_unit_spheres() {
    // Bounds (asserted): mean relative error < 3% at every level, < 1.5% at level 5; max relative error
    // beyond 5 edge lengths from the source < 10%.
    for (level, mean_bound) in [(3usize, 0.03), (4, 0.03), (5, 0.015)] {
        let mesh = icosphere(level);
        let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
        let h = mesh.mean_edge_length();
        let mut means = Vec::new();
        let mut maxes = Vec::new();
        for s in [0usize, 7, mesh.vertex_count() / 2, mesh.vertex_count() - 1] {
            let d = geo.distances_from(&[s]).unwrap();
            assert_eq!(d[s], 0.0);
            let exact = great_circle(&mesh, s);
            let (mean, max) = relative_errors(&d, &exact, 5.0 * h);
            means.push(mean);
            maxes.push(max);
        }
        let mean = means.iter().sum::<f64>() / means.len() as f64;
        let max = maxes.iter().cloned().fold(0.0, f64::max);
        println!(
            "icosphere level {level}: {} vertices, h = {h:.4}: heat method mean rel. error {:.3}%, max rel. error (d > 5h) {:.3}%",
            mesh.vertex_count(),
            100.0 * mean,
            100.0 * max
        );
        assert!(mean < mean_bound, "level {level}: mean relative error {mean}");
        assert!(max < 0.10, "level {level}: max relative error {max}");
    }
}

#[test]
fn heat_method_time_multiplier_and_consistent_mass() {
    let mesh = icosphere(4);
    let exact = great_circle(&mesh, 3);
    let h = mesh.mean_edge_length();
    for opts in [
        HeatOptions { time_multiplier: 0.5, ..Default::default() },
        HeatOptions { time_multiplier: 4.0, ..Default::default() },
        HeatOptions { mass: cubecorr::operators::MassKind::Consistent, ..Default::default() },
    ] {
        let geo = HeatGeodesics::new(&mesh, &opts).unwrap();
        assert!((geo.time() - opts.time_multiplier * h * h).abs() < 1e-12);
        let d = geo.distances_from(&[3]).unwrap();
        let (mean, max) = relative_errors(&d, &exact, 5.0 * h);
        println!("icosphere level 4, {opts:?}: mean rel. error {:.3}%, max (d > 5h) {:.3}%", 100.0 * mean, 100.0 * max);
        assert!(mean < 0.06, "{opts:?}: {mean}");
    }
    assert!(HeatGeodesics::new(&mesh, &HeatOptions { time_multiplier: 0.0, ..Default::default() }).is_err());
    assert!(HeatGeodesics::new(&mesh, &HeatOptions { block_columns: 0, ..Default::default() }).is_err());
}

#[test]
fn heat_method_on_flat_patch() {
    // Bounds: mean relative error < 3%, max relative error beyond 5 h < 10% (Neumann boundary: the largest
    // errors are near the patch corners).
    let n = 40;
    let mesh = jittered_patch(n);
    let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
    let centre = (n / 2) * (n + 1) + n / 2;
    let pc = mesh.positions[centre];
    let exact: Vec<f64> = mesh.positions.iter().map(|p| (*p - pc).length()).collect();
    let h = mesh.mean_edge_length();
    let d = geo.distances_from(&[centre]).unwrap();
    let (mean, max) = relative_errors(&d, &exact, 5.0 * h);
    let fm = fast_marching_distances(&mesh, &[centre]).unwrap();
    let (fm_mean, fm_max) = relative_errors(&fm, &exact, 5.0 * h);
    let dj = dijkstra_distances(&mesh, &[centre]).unwrap();
    let (dj_mean, _) = relative_errors(&dj, &exact, 5.0 * h);
    println!(
        "flat jittered patch {} vertices: heat mean {:.3}% max(d>5h) {:.3}%; fast marching mean {:.3}% max {:.3}%; Dijkstra mean {:.3}%",
        mesh.vertex_count(),
        100.0 * mean,
        100.0 * max,
        100.0 * fm_mean,
        100.0 * fm_max,
        100.0 * dj_mean
    );
    assert!(mean < 0.03, "mean relative error {mean}");
    assert!(max < 0.10, "max relative error {max}");
    assert!(fm_mean < 0.05, "fast marching mean relative error {fm_mean}");
    // Edge paths are never shorter than the straight line.
    assert!(dj.iter().zip(&exact).all(|(a, e)| *a >= e - 1e-12));
}

#[test]
fn fast_marching_on_sphere() {
    let mesh = icosphere(4);
    let exact = great_circle(&mesh, 0);
    let fm = fast_marching_distances(&mesh, &[0]).unwrap();
    let (mean, max) = relative_errors(&fm, &exact, 5.0 * mesh.mean_edge_length());
    println!("icosphere level 4: fast marching mean rel. error {:.3}%, max (d > 5h) {:.3}%", 100.0 * mean, 100.0 * max);
    assert!(mean < 0.05);
}

#[test]
fn heat_method_is_nearly_symmetric() {
    // |d(a, b) - d(b, a)| < 2% of the exact distance for pairs at least 5 edges apart.
    let mesh = icosphere(4);
    let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
    let vs = [0usize, 100, 555, 1200, 2000, 2561];
    let fields: Vec<Vec<f64>> = vs.iter().map(|&v| geo.distances_from(&[v]).unwrap()).collect();
    let h = mesh.mean_edge_length();
    let mut worst = 0.0f64;
    for i in 0..vs.len() {
        for j in (i + 1)..vs.len() {
            let exact = mesh.positions[vs[i]].dot(mesh.positions[vs[j]]).clamp(-1.0, 1.0).acos();
            if exact > 5.0 * h {
                let asym = (fields[i][vs[j]] - fields[j][vs[i]]).abs() / exact;
                worst = worst.max(asym);
            }
        }
    }
    println!("icosphere level 4: worst asymmetry |d(a,b) - d(b,a)| / d = {:.4}%", 100.0 * worst);
    assert!(worst < 0.02, "asymmetry {worst}");
}

#[test]
fn batched_fields_equal_single_solves_and_point_sources_work() {
    let mesh = icosphere(3);
    let geo = HeatGeodesics::new(&mesh, &HeatOptions { block_columns: 3, ..Default::default() }).unwrap();
    let sources = [5usize, 17, 17, 300, 641, 0, 9];
    let mut seen = Vec::new();
    geo.for_each_field(&sources, &cubecorr::Progress::none(), |i, field| {
        let single = geo.distances_from(&[sources[i]]).unwrap();
        let diff = field.iter().zip(&single).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(diff < 1e-10, "batched field {i} differs by {diff}");
        seen.push(i);
    })
    .unwrap();
    assert_eq!(seen, (0..sources.len()).collect::<Vec<_>>());

    // A surface point at a vertex corner equals that vertex source.
    let [a, _, _] = mesh.faces[10];
    let dp = geo.distances_from_point(SurfacePoint { face: 10, bary: [1.0, 0.0, 0.0] }).unwrap();
    let dv = geo.distances_from(&[a]).unwrap();
    assert!(dp.iter().zip(&dv).all(|(x, y)| (x - y).abs() < 1e-10));
    // The face centroid: distances to the corners are small, far points agree with the great circle.
    let c = (mesh.positions[mesh.faces[10][0]] + mesh.positions[mesh.faces[10][1]] + mesh.positions[mesh.faces[10][2]]).normalize();
    let dc = geo.distances_from_point(SurfacePoint { face: 10, bary: [1.0 / 3.0; 3] }).unwrap();
    let exact: Vec<f64> = mesh.positions.iter().map(|p| p.dot(c).clamp(-1.0, 1.0).acos()).collect();
    let (mean, _) = relative_errors(&dc, &exact, 0.0);
    assert!(mean < 0.04, "point source mean relative error {mean}");

    // Bad sources are errors, not panics.
    assert!(geo.distances_from(&[]).is_err());
    assert!(geo.distances_from(&[mesh.vertex_count()]).is_err());
    assert!(geo.distances_from_point(SurfacePoint { face: mesh.face_count(), bary: [1.0, 0.0, 0.0] }).is_err());
}

#[test]
fn distances_scale_with_the_mesh() {
    let mesh = icosphere(3);
    let big = mesh.transformed(|p| p * 1e3);
    let d1 = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap().distances_from(&[4]).unwrap();
    let d2 = HeatGeodesics::new(&big, &HeatOptions::default()).unwrap().distances_from(&[4]).unwrap();
    for (a, b) in d1.iter().zip(&d2) {
        assert!((a * 1e3 - b).abs() <= 1e-6 * b.max(1.0), "{a} vs {b}");
    }
}

#[test]
fn accuracy_by_distance_from_the_source() {
    // Mean relative error in rings of one mean edge length h around a source on the 10242-vertex sphere.
    // Bounds: heat method < 20% within the first ring, < 3% beyond 4h; fast marching < 0.5% everywhere.
    let mesh = icosphere(5);
    let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
    let h = mesh.mean_edge_length();
    let s = 1000;
    let d = geo.distances_from(&[s]).unwrap();
    let fm = fast_marching_distances(&mesh, &[s]).unwrap();
    let exact = great_circle(&mesh, s);
    for k in 0..10 {
        let (lo, hi) = (k as f64 * h, (k + 1) as f64 * h);
        let (mut eh, mut ef, mut count) = (0.0, 0.0, 0usize);
        for v in 0..mesh.vertex_count() {
            if v != s && exact[v] > lo && exact[v] <= hi {
                eh += (d[v] - exact[v]).abs() / exact[v];
                ef += (fm[v] - exact[v]).abs() / exact[v];
                count += 1;
            }
        }
        let (eh, ef) = (eh / count as f64, ef / count as f64);
        println!("distance ({k}h, {}h]: {count} vertices, heat {:.3}%, fast marching {:.3}%", k + 1, 100.0 * eh, 100.0 * ef);
        assert!(eh < if k == 0 { 0.20 } else if k < 4 { 0.10 } else { 0.03 }, "ring {k}: heat {eh}");
        assert!(ef < 0.005, "ring {k}: fast marching {ef}");
    }
}

/// Flat strip mesh of `rows` x `cols` isosceles triangles with base 1 and height `height` (alternate rows
/// shifted by half a base): for `height` < 0.5 every interior edge along the rows is opposite two obtuse
/// angles (126.9 deg at 0.25), i.e. the mesh is not Delaunay and the cotan weights of those edges are negative,
/// as on the Sumner poses.
fn obtuse_strip(rows: usize, cols: usize, height: f64) -> TriMesh {
    let mut positions = Vec::new();
    for j in 0..=rows {
        let shift = if j % 2 == 1 { 0.5 } else { 0.0 };
        for i in 0..=cols {
            positions.push(Vec3::new(i as f64 + shift, j as f64 * height, 0.0));
        }
    }
    let id = |i: usize, j: usize| j * (cols + 1) + i;
    let mut faces = Vec::new();
    for j in 0..rows {
        for i in 0..cols {
            if j % 2 == 0 {
                // row j unshifted, row j + 1 shifted right by 1/2
                faces.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                if i + 1 < cols {
                    faces.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
                }
            } else {
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            }
        }
    }
    TriMesh::new(positions, faces)
}

#[test]
fn heat_method_on_an_obtuse_mesh() {
    // The heat method runs on the intrinsic Delaunay triangulation by default and stays accurate where the
    // mesh's own cotan weights are negative; on the mesh's own triangles its far field breaks down, and fast
    // marching (whose obtuse triangles fall back to edge updates) overestimates. Bounds asserted for the
    // default; the other two are printed (measured: 46% and 12% mean).
    let mesh = obtuse_strip(160, 40, 0.25);
    let source = 0;
    let ps = mesh.positions[source];
    let exact: Vec<f64> = mesh.positions.iter().map(|p| (*p - ps).length()).collect();
    let h = mesh.mean_edge_length();
    let far = exact.iter().cloned().fold(0.0, f64::max) / h;
    assert!(far > 60.0, "the test needs a far field: {far} h");
    let run = |opts: HeatOptions| relative_errors(&HeatGeodesics::new(&mesh, &opts).unwrap().distances_from(&[source]).unwrap(), &exact, 5.0 * h);
    let (mean, max) = run(HeatOptions::default());
    let (ext_mean, ext_max) = run(HeatOptions { intrinsic_delaunay: false, ..HeatOptions::default() });
    let (fm_mean, fm_max) = relative_errors(&fast_marching_distances(&mesh, &[source]).unwrap(), &exact, 5.0 * h);
    println!(
        "obtuse strip {} vertices (126.9 deg angles), farthest vertex {far:.0} h: heat method mean {:.2}% max(d>5h) {:.2}%; \
         on the mesh's own triangles mean {:.2}% max {:.2}%; fast marching mean {:.2}% max {:.2}%",
        mesh.vertex_count(),
        100.0 * mean,
        100.0 * max,
        100.0 * ext_mean,
        100.0 * ext_max,
        100.0 * fm_mean,
        100.0 * fm_max
    );
    assert!(mean < 0.01, "heat method mean relative error {mean}");
    assert!(max < 0.08, "heat method max relative error {max}");
}
