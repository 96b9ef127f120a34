//! Evaluation: NGE of known maps, CQC and summaries, border vertices, SVG/CSV output, NID, and (when the data
//! is present) a Sumner cat pose pair.

use cubecorr::eval::{
    border_vertices, cqc_csv, cqc_curve, cqc_svg, evaluate_point_map, evaluate_vertex_map, nid, normalized_geodesic_errors,
    normalized_geodesic_errors_at_points, summarize, FastMarchingGeodesics, GeodesicSolver, GroundTruth, HeatGeodesics,
    HeatOptions, NidOptions, CQC_MAX_R,
};
use cubecorr::math::Vec3;
use cubecorr::nearest_point::SurfacePoint;
use cubecorr::{Progress, TriMesh};

/// Regular flat grid of n x n squares of side `h`, both diagonals in the same direction.
fn grid(n: usize, h: f64) -> TriMesh {
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            positions.push(Vec3::new(i as f64 * h, j as f64 * h, 0.0));
        }
    }
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut faces = Vec::new();
    for j in 0..n {
        for i in 0..n {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(positions, faces)
}

/// A UV sphere-like closed mesh: an octahedron subdivided `level` times and projected, scaled by `axes`.
fn ellipsoid(level: usize, axes: Vec3) -> TriMesh {
    let mut positions = vec![
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ];
    let mut faces: Vec<[usize; 3]> =
        vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
    for _ in 0..level {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::new();
        for &[a, b, c] in &faces {
            let mut m = |x: usize, y: usize| {
                *mid.entry((x.min(y), x.max(y))).or_insert_with(|| {
                    positions.push(((positions[x] + positions[y]) * 0.5).normalize());
                    positions.len() - 1
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    TriMesh::new(positions.into_iter().map(|p| p * axes).collect(), faces)
}

#[test]
fn perfect_map_has_zero_error() {
    let mesh = ellipsoid(4, Vec3::ONE);
    let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
    let map: Vec<usize> = (0..mesh.vertex_count()).collect();
    let e = evaluate_vertex_map(&mesh, &geo, &map, &GroundTruth::Identity, &Progress::none()).unwrap();
    assert_eq!(e.errors.len(), mesh.vertex_count());
    assert!(e.errors.iter().all(|&x| x == 0.0));
    let s = summarize(&e.errors);
    assert_eq!(s.mean, 0.0);
    assert_eq!(s.cqc_025, 1.0);
    assert_eq!(s.cqc_area, 1.0);
}

#[test]
fn shifted_map_error_equals_the_shift() {
    // Grid on [0, 1]^2 with 40 x 40 cells; the map sends (i, j) to (i + 5, j): the true distance is 5 h
    // = 0.125 (the area is 1, so NGE = 0.125). Evaluated on interior vertices (>= 5 cells from the border)
    // given as .vts-style pairs. Bounds: fast marching within 0.1% of 0.125 (exact along grid lines); the heat
    // method within 10% (measured: mean 4.8% short, worst 8.3%: on this regular grid the heat method is 4-5%
    // short along the axis directions, its known grid anisotropy, not an evaluation error).
    let n = 40;
    let h = 1.0 / n as f64;
    let mesh = grid(n, h);
    let heat = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
    let fm = FastMarchingGeodesics::new(&mesh).unwrap();
    let id = |i: usize, j: usize| j * (n + 1) + i;
    let mut map: Vec<usize> = (0..mesh.vertex_count()).collect();
    let (mut src, mut tgt) = (Vec::new(), Vec::new());
    for j in 5..=n - 5 {
        for i in 5..=n - 10 {
            map[id(i, j)] = id(i + 5, j);
            src.push(id(i, j));
            tgt.push(id(i, j));
        }
    }
    let gt = GroundTruth::Pairs { src, tgt };
    let expected = 5.0 * h;
    let solvers: [(&dyn GeodesicSolver, f64); 2] = [(&fm, 0.001), (&heat, 0.10)];
    for (geo, bound) in solvers {
        let e = evaluate_vertex_map(&mesh, geo, &map, &gt, &Progress::none()).unwrap();
        let worst = e.errors.iter().map(|x| (x - expected).abs() / expected).fold(0.0, f64::max);
        let s = summarize(&e.errors);
        println!(
            "shifted map ({}): {} matches, mean NGE {:.5} (expected {expected}), worst relative deviation {:.3}%",
            geo.method_name(),
            s.count,
            s.mean,
            100.0 * worst
        );
        assert!(worst < bound, "{}: worst relative deviation {worst}", geo.method_name());

        // The same through the low-level function with the roles swapped (symmetric trick).
        let predicted: Vec<usize> = e.source_vertices.iter().map(|&s| map[s]).collect();
        let e2 = normalized_geodesic_errors(&mesh, geo, &e.truth_vertices, &predicted).unwrap();
        for (a, b) in e.errors.iter().zip(&e2) {
            assert!((a - b).abs() < bound * expected);
        }

        // Surface points at the vertices give the same errors.
        let points: Vec<SurfacePoint> = (0..mesh.vertex_count())
            .map(|v| {
                let f = mesh.faces.iter().position(|f| f.contains(&map[v])).unwrap();
                let k = mesh.faces[f].iter().position(|&x| x == map[v]).unwrap();
                let mut bary = [0.0; 3];
                bary[k] = 1.0;
                SurfacePoint { face: f, bary }
            })
            .collect();
        let ep = evaluate_point_map(&mesh, geo, &points, &gt, &Progress::none()).unwrap();
        for (a, b) in e.errors.iter().zip(&ep.errors) {
            assert!((a - b).abs() < 1e-12);
        }
        // Face [id(i,j), id(i+1,j), id(i+1,j+1)] at i = 25, j = 20: the midpoint of its first edge is 5.5 h from
        // vertex (20, 20).
        let v = id(20, 20);
        let f = 2 * (20 * n + 25);
        let half = SurfacePoint { face: f, bary: [0.5, 0.5, 0.0] };
        let eh = normalized_geodesic_errors_at_points(&mesh, geo, &[half], &[v], &Progress::none()).unwrap();
        assert!((eh[0] - 5.5 * h).abs() < bound * 5.5 * h, "half-edge point error {}", eh[0]);
    }
}

#[test]
fn bad_inputs_are_errors() {
    let mesh = grid(4, 1.0);
    let geo = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
    assert!(normalized_geodesic_errors(&mesh, &geo, &[0, 1], &[0]).is_err());
    assert!(normalized_geodesic_errors(&mesh, &geo, &[100], &[0]).is_err());
    let other = grid(3, 1.0);
    assert!(normalized_geodesic_errors(&other, &geo, &[0], &[0]).is_err());
    let map = vec![0usize; 10];
    assert!(evaluate_vertex_map(&mesh, &geo, &map, &GroundTruth::Identity, &Progress::none()).is_err());
    // Cancellation surfaces as an error.
    let cancel = |_: &str, _: f64| false;
    let p = Progress::new(&cancel);
    let all: Vec<usize> = (0..mesh.vertex_count()).collect();
    assert!(matches!(
        cubecorr::eval::normalized_geodesic_errors_with_progress(&mesh, &geo, &all, &all, &p),
        Err(cubecorr::Error::Cancelled)
    ));
}

#[test]
fn cqc_is_monotone_and_bounded() {
    let errors: Vec<f64> = (0..1000).map(|i| ((i * 7919) % 1000) as f64 / 2000.0).collect();
    let curve = cqc_curve(&errors, CQC_MAX_R, 101);
    assert_eq!(curve.len(), 101);
    assert_eq!(curve[0].0, 0.0);
    assert!((curve[100].0 - 0.25).abs() < 1e-15);
    for w in curve.windows(2) {
        assert!(w[1].0 > w[0].0 && w[1].1 >= w[0].1);
    }
    assert!(curve.iter().all(|&(_, f)| (0.0..=1.0).contains(&f)));
    // errors uniform on {0, 0.0005, ..., 0.4995}: F(0.25) = 501 / 1000.
    assert!((curve[100].1 - 0.501).abs() < 1e-12);
    assert!(cqc_curve(&errors, 0.25, 0).is_empty());
    assert_eq!(cqc_curve(&errors, 0.25, 1).len(), 1);
    let csv = cqc_csv(&curve);
    assert!(csv.starts_with("r,fraction\n"));
    assert_eq!(csv.lines().count(), 102);
}

#[test]
fn summary_of_known_arrays() {
    let s = summarize(&[0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.5]);
    assert_eq!(s.count, 11);
    assert!((s.mean - 0.95 / 11.0).abs() < 1e-12);
    assert!((s.median - 0.05).abs() < 1e-12);
    // p95 at position 0.95 * 10 = 9.5: halfway between 0.09 and 0.5.
    assert!((s.p95 - 0.295).abs() < 1e-12);
    assert!((s.p99 - (0.09 + 0.9 * 0.41)).abs() < 1e-12);
    assert_eq!(s.max, 0.5);
    assert!((s.cqc_025 - 3.0 / 11.0).abs() < 1e-12);
    assert!((s.cqc_05 - 6.0 / 11.0).abs() < 1e-12);
    assert!((s.cqc_10 - 10.0 / 11.0).abs() < 1e-12);
    // Area: mean of max(0, 1 - e / 0.25).
    let area: f64 = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09].iter().map(|e| 1.0 - e / 0.25).sum::<f64>() / 11.0;
    assert!((s.cqc_area - area).abs() < 1e-12);
    // The area agrees with a fine trapezoid integration of the sampled curve.
    let curve = cqc_curve(&[0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.5], 0.25, 25001);
    let trap: f64 = curve.windows(2).map(|w| (w[1].0 - w[0].0) * 0.5 * (w[0].1 + w[1].1)).sum::<f64>() / 0.25;
    assert!((trap - s.cqc_area).abs() < 1e-3);
    // Empty input and NaN (a failed match).
    let e = summarize(&[]);
    assert_eq!(e.count, 0);
    assert!(e.mean.is_nan());
    let n = summarize(&[0.0, f64::NAN]);
    assert_eq!(n.cqc_025, 0.5);
    assert!(n.max.is_infinite());
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("\"cqc_area\""));
}

#[test]
fn border_vertex_selection() {
    use std::f64::consts::PI;
    let at = |theta: f64, phi: f64| Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
    let pts = vec![
        at(0.05 * PI, PI),          // 0: near the north pole
        at(0.5 * PI, PI),           // 1: equator, phi = pi: not border
        at(0.95 * PI, 0.7 * PI),    // 2: near the south pole
        at(0.5 * PI, 0.1 * PI),     // 3: phi = 0.1 pi < 0.2 pi
        at(0.5 * PI, 1.9 * PI),     // 4: phi = 1.9 pi > 1.8 pi
        at(0.5 * PI, 0.25 * PI),    // 5: not border
        at(0.15 * PI, 1.0 * PI),    // 6: theta 0.15 pi: not border at 10%, border at 20%
        Vec3::new(1.0, -1e-9, 0.0),   // 7: phi = 2 pi - 1e-9, just below the seam: border
        Vec3::new(1.0, 1e-9, 0.0),    // 8: phi = 1e-9, just above the seam: border
        at(0.5 * PI, 1.5 * PI) * 3.0, // 9: radius 3, phi = 1.5 pi: not border
    ];
    assert_eq!(border_vertices(&pts, 0.1), vec![0, 2, 3, 4, 7, 8]);
    assert_eq!(border_vertices(&pts, 0.2), vec![0, 2, 3, 4, 5, 6, 7, 8]);
    // Bounds are inclusive; margin 0 still catches the poles.
    assert_eq!(border_vertices(&[Vec3::Z, Vec3::X, Vec3::Y], 0.0), vec![0, 1]);
}

#[test]
fn svg_is_well_formed() {
    let a = cqc_curve(&[0.0, 0.01, 0.1], 0.25, 11);
    let b = cqc_curve(&[0.05, 0.2], 0.25, 11);
    let svg = cqc_svg(&[("cube <map> & co", &a), ("equirect", &b)]);
    assert!(svg.starts_with("<svg"));
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<polyline").count(), 2);
    assert!(svg.contains("cube &lt;map&gt; &amp; co"));
    assert!(!svg.contains("<map>"));
    // Every opened tag is closed or self-closing.
    let opened = svg.matches("<text").count();
    assert_eq!(opened, svg.matches("</text>").count());
    let empty = cqc_svg(&[]);
    assert!(empty.starts_with("<svg") && empty.contains("</svg>"));
}

#[test]
fn nid_is_zero_for_similar_shapes_and_positive_for_stretched() {
    let a = ellipsoid(3, Vec3::ONE);
    let b = ellipsoid(3, Vec3::splat(2.5));
    let c = ellipsoid(3, Vec3::new(1.0, 1.0, 2.0));
    let ga = HeatGeodesics::new(&a, &HeatOptions::default()).unwrap();
    let gb = HeatGeodesics::new(&b, &HeatOptions::default()).unwrap();
    let gc = HeatGeodesics::new(&c, &HeatOptions::default()).unwrap();
    let all = NidOptions { max_sources: None, ..Default::default() };
    let same = nid(&a, &ga, &b, &gb, &GroundTruth::Identity, &all, &Progress::none()).unwrap();
    let stretched = nid(&a, &ga, &c, &gc, &GroundTruth::Identity, &all, &Progress::none()).unwrap();
    let sampled = nid(&a, &ga, &c, &gc, &GroundTruth::Identity, &NidOptions { max_sources: Some(60), seed: 3 }, &Progress::none()).unwrap();
    println!("NID: scaled copy {same:.3e}, stretched ellipsoid {stretched:.4} (all pairs), {sampled:.4} (60 sources)");
    assert!(same < 1e-9, "scaled copy NID {same}");
    assert!(stretched > 0.02, "stretched NID {stretched}");
    assert!((sampled - stretched).abs() < 0.2 * stretched);
}

/// Sumner cat: the identity map between two poses has zero error; the NID of the pair is in the seed's range.
#[test]
fn sumner_cat_pair_if_present() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/sumner/");
    let read = |name: &str| -> Option<TriMesh> {
        let path = format!("{dir}{name}");
        cubecorr::mesh::io::read_mesh_file(std::path::Path::new(&path), &Default::default()).ok().map(|m| m.mesh)
    };
    let (Some(a), Some(b)) = (read("cat-01.obj"), read("cat-02.obj")) else {
        println!("skipping: Sumner cat meshes not found under {dir}");
        return;
    };
    let ga = HeatGeodesics::new(&a, &HeatOptions::default()).unwrap();
    let gb = HeatGeodesics::new(&b, &HeatOptions::default()).unwrap();
    let map: Vec<usize> = (0..a.vertex_count()).collect();
    let e = evaluate_vertex_map(&b, &gb, &map[..], &GroundTruth::Identity, &Progress::none()).unwrap();
    assert!(e.errors.iter().all(|&x| x == 0.0));
    let v = nid(&a, &ga, &b, &gb, &GroundTruth::Identity, &NidOptions { max_sources: Some(200), seed: 1 }, &Progress::none()).unwrap();
    println!("Sumner cat-01 -> cat-02 NID (200 sampled sources) = {:.2} x 1e-3", v * 1e3);
    assert!(v > 1e-3 && v < 0.3, "NID {v}");
}
