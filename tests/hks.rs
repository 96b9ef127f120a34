//! Tests of the heat kernel signature (`cubecorr::hks`): rigid-motion and scale invariance, constancy on a
//! round sphere, option handling.


use cubecorr::hks::{hks, HksOptions, HksSolver};
use cubecorr::math::{Mat3, Vec3};
use cubecorr::operators::MassKind;
use cubecorr::{Error, Progress, TriMesh};

/// Icosphere of radius 1: icosahedron subdivided `level` times (10 * 4^level + 2 vertices), CCW outward.
fn icosphere(level: usize) -> TriMesh {
    cubecorr::mesh::generate::icosphere(level as u32)
}

/// A deterministic pseudo-random number in [-1, 1) (splitmix64).
fn rand_signed(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    ((z >> 11) as f64) / (1u64 << 52) as f64 - 1.0
}

/// Icosphere squashed into an ellipsoid (1, 0.7, 0.5) with 3 % radial noise: no symmetry left.
fn noisy_ellipsoid(level: usize) -> TriMesh {
    let mut m = icosphere(level);
    let mut s = 12345u64;
    for p in &mut m.positions {
        let r = 1.0 + 0.03 * rand_signed(&mut s);
        *p = Vec3::new(p.x, 0.7 * p.y, 0.5 * p.z) * r;
    }
    m
}


/// max_x |a(x) - b(x)| / max_x |b(x)| over all times.
fn rel_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0f64, f64::max) / scale
        })
        .fold(0.0, f64::max)
}

/// HKS is invariant to a rigid motion and (after the unit-area normalisation) to scale 1e-3 and 1e3.
/// Bound: relative difference (max over vertices and times, relative to the max of the signal) < 1e-8; the
/// differences come only from rounding of the transformed coordinates.
#[test]
fn invariant_to_rigid_motion_and_scale() {
    let mesh = noisy_ellipsoid(3); // 642 vertices, no symmetry
    let opts = HksOptions { k: 60, ..Default::default() };
    let base = hks(&mesh, &opts, &Progress::none()).unwrap();
    assert_eq!(base.len(), opts.times.len());
    assert!(base.iter().all(|h| h.len() == mesh.vertex_count() && h.iter().all(|v| v.is_finite() && *v > 0.0)));
    let rot = Mat3::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 1.234);
    let t = Vec3::new(3.0, -7.0, 11.0);
    let cases: Vec<(&str, TriMesh)> = vec![
        ("rigid", mesh.transformed(|p| rot * p + t)),
        ("scale 1e-3", mesh.transformed(|p| p * 1e-3 + t * 1e-3)),
        ("scale 1e3", mesh.transformed(|p| rot * p * 1e3)),
    ];
    for (name, m) in cases {
        let h = hks(&m, &opts, &Progress::none()).unwrap();
        let d = rel_diff(&h, &base);
        println!("{name}: relative difference {d:.2e}");
        assert!(d < 1e-8, "{name}: relative difference {d:e}");
    }
}

/// On a round sphere the HKS is constant over vertices (addition theorem: sum over a full l-multiplet of
/// Y_lm^2 is constant). Icosphere level 4 (2562 vertices), k = 196 = full multiplets l <= 13 (the
/// truncation error exp(-lambda_14 t) is < 1e-11 for t >= 0.01 on the unit-area sphere). The spread left is
/// discretisation (the icosphere's triangles are not all equal); bound: (max - min) / mean < 1 % at
/// t = 0.01 (measured 0.43 % consistent, 0.59 % lumped) and < 1e-3 at t >= 0.0625 (measured <= 5.7e-4);
/// the vertex mean matches the analytic sum_l (2l+1) exp(-4 pi l(l+1) t)
/// within 1 %.
#[test]
fn constant_on_round_sphere() {
    let mesh = icosphere(4);
    for mass in [MassKind::Consistent, MassKind::Lumped] {
        let opts = HksOptions { k: 196, mass, ..Default::default() };
        let h = hks(&mesh, &opts, &Progress::none()).unwrap();
        for (t, sig) in opts.times.iter().zip(&h) {
            let mean = sig.iter().sum::<f64>() / sig.len() as f64;
            let (lo, hi) = sig.iter().fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
            let spread = (hi - lo) / mean;
            println!("{mass:?} t = {t}: mean {mean:.6}, relative spread {spread:.2e}");
            let bound = if *t >= 0.0625 { 1e-3 } else { 1e-2 };
            assert!(spread < bound, "{mass:?} t = {t}: spread {spread:e}");
            // Analytic: sum_l (2l + 1) exp(-4 pi l (l + 1) t) on the unit-area sphere (r^2 = 1 / (4 pi)).
            let analytic: f64 = (0..60)
                .map(|l| (2 * l + 1) as f64 * (-4.0 * std::f64::consts::PI * (l * (l + 1)) as f64 * t).exp())
                .sum();
            let rel = (mean - analytic).abs() / analytic;
            println!("    analytic mean {analytic:.6}, relative error of the mean {rel:.2e}");
            assert!(rel < 1e-2, "t = {t}: mean {mean}, analytic {analytic}");
        }
    }
}

#[test]
fn solver_reuse_and_k_clamping() {
    let mesh = icosphere(1); // 42 vertices
    let opts = HksOptions { k: 500, ..Default::default() };
    // k >= #V is clamped to #V - 1.
    let solver = HksSolver::new(&mesh, &opts, &Progress::none()).unwrap();
    assert_eq!(solver.eigenpairs().len(), 41);
    assert_eq!(solver.vertex_count(), 42);
    let clamped = HksSolver::new(&mesh, &HksOptions { k: 41, ..Default::default() }, &Progress::none()).unwrap();
    let (a, b) = (solver.evaluate_many(&opts.times), clamped.evaluate_many(&opts.times));
    assert!(rel_diff(&a, &b) < 1e-12);
    // evaluate(t) agrees with hks() at the same times.
    let direct = hks(&mesh, &opts, &Progress::none()).unwrap();
    assert!(rel_diff(&direct, &a) < 1e-14);
    // HKS decreases with t at every vertex (each term does).
    for w in a.windows(2) {
        // times are descending: [1, 0.5, ...], so the later (smaller t) signal is larger.
        assert!(w[0].iter().zip(&w[1]).all(|(x, y)| x <= y));
    }
}

#[test]
fn invalid_inputs_are_errors() {
    let mesh = icosphere(1);
    let p = Progress::none();
    assert!(matches!(hks(&mesh, &HksOptions { k: 0, ..Default::default() }, &p), Err(Error::InvalidOption { name: "k", .. })));
    assert!(matches!(
        hks(&mesh, &HksOptions { times: vec![], ..Default::default() }, &p),
        Err(Error::InvalidOption { name: "times", .. })
    ));
    assert!(matches!(
        hks(&mesh, &HksOptions { times: vec![1.0, -0.1], ..Default::default() }, &p),
        Err(Error::InvalidOption { name: "times", .. })
    ));
    let mut bad = mesh.clone();
    bad.faces[3][1] = 1000;
    assert!(matches!(hks(&bad, &HksOptions::default(), &p), Err(Error::Mesh(_))));
    let mut nan = mesh.clone();
    nan.positions[5].x = f64::NAN;
    assert!(matches!(hks(&nan, &HksOptions::default(), &p), Err(Error::Mesh(_))));
    assert!(matches!(hks(&TriMesh::default(), &HksOptions::default(), &p), Err(Error::Mesh(_))));
    let cb = |_: &str, _: f64| false;
    assert_eq!(hks(&mesh, &HksOptions { k: 10, ..Default::default() }, &Progress::new(&cb)), Err(Error::Cancelled));
}

#[test]
fn defaults_are_documented_values() {
    let o = HksOptions::default();
    assert_eq!(o.k, 200);
    assert_eq!(o.times, vec![1.0, 0.5, 0.25, 0.125, 0.0625, 0.01]);
    assert_eq!(o.mass, MassKind::Consistent);
}
