//! Rotational alignment: spherical harmonics, Wigner-d, SO(3) correlation (against brute force) and recovery of
//! random rotations of a generated shape.

use std::f64::consts::PI;

use cubecorr::align::*;
use cubecorr::math::{Mat3, Vec3};
use cubecorr::nearest_point::MeshLocator;
use cubecorr::Progress;
use rustfft::num_complex::Complex64;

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
    fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * self.uniform()).cos()
    }
    fn unit(&mut self) -> Vec3 {
        Vec3::new(self.normal(), self.normal(), self.normal()).normalize()
    }
    fn rotation(&mut self) -> Mat3 {
        let q = glam::DQuat::from_xyzw(self.normal(), self.normal(), self.normal(), self.normal()).normalize();
        Mat3::from_quat(q)
    }
}

/// Icosphere with `n` subdivisions (unit sphere), CCW outward.
fn icosphere(n: usize) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let m = cubecorr::mesh::generate::icosphere(n as u32);
    (m.positions, m.faces)
}

/// The generated test shape: an icosphere with a smooth non-symmetric radial bump field. Returns the shape, its
/// sphere positions (normalised shape positions) and a smooth non-symmetric signal: a sum of Gaussians of the
/// geodesic distance to 4 random points with different widths and amplitudes.
fn bumpy_sphere(subdiv: usize, seed: u64) -> (Vec<Vec3>, Vec<Vec3>, Vec<[usize; 3]>, Vec<f64>) {
    let (ico, faces) = icosphere(subdiv);
    let mut rng = Rng(seed);
    let bumps: Vec<(Vec3, f64, f64)> = (0..5).map(|_| (rng.unit(), 0.1 + 0.2 * rng.uniform(), 0.3 + 0.4 * rng.uniform())).collect();
    let shape: Vec<Vec3> = ico
        .iter()
        .map(|&p| {
            let r: f64 = 1.0 + bumps.iter().map(|&(c, a, s)| a * (-(p.dot(c).clamp(-1.0, 1.0).acos() / s).powi(2)).exp()).sum::<f64>();
            p * r
        })
        .collect();
    let sphere: Vec<Vec3> = shape.iter().map(|p| p.normalize()).collect();
    let centres: Vec<(Vec3, f64, f64)> = (0..4).map(|i| (rng.unit(), 1.0 + i as f64 * 0.6, 0.35 + 0.15 * i as f64)).collect();
    let signal = sphere
        .iter()
        .map(|&p| centres.iter().map(|&(c, a, s)| a * (-0.5 * (p.dot(c).clamp(-1.0, 1.0).acos() / s).powi(2)).exp()).sum())
        .collect();
    (shape, sphere, faces, signal)
}

/// Random coefficients of a real band-limited function (f_{l,-m} = (-1)^m conj f_lm), decaying with l.
fn random_real_coeffs(b: usize, rng: &mut Rng) -> ShCoefficients {
    let mut c = ShCoefficients::zeros(b);
    for l in 0..b {
        let amp = 1.0 / (1.0 + l as f64);
        c.coeffs[ShCoefficients::index(l, 0)] = Complex64::new(amp * rng.normal(), 0.0);
        for m in 1..=l as i64 {
            let z = Complex64::new(rng.normal(), rng.normal()) * amp;
            c.coeffs[ShCoefficients::index(l, m)] = z;
            let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
            c.coeffs[ShCoefficients::index(l, -m)] = z.conj() * sign;
        }
    }
    c
}

fn max_diff(a: &ShCoefficients, b: &ShCoefficients) -> f64 {
    a.coeffs.iter().zip(&b.coeffs).map(|(x, y)| (x - y).norm()).fold(0.0, f64::max)
}

#[test]
fn dh_weights_integrate_legendre() {
    for b in [4usize, 16, 64] {
        let w = dh_weights(b);
        assert_eq!(w.len(), 2 * b);
        // int_0^pi P_l(cos t) sin t dt = 2 delta_l0, exact for l < 2B.
        for l in 0..2 * b {
            let s: f64 = w
                .iter()
                .enumerate()
                .map(|(j, &wj)| {
                    let x = grid_theta(b, j).cos();
                    // Legendre P_l via the Bonnet recurrence.
                    let (mut p0, mut p1) = (1.0, x);
                    if l == 0 {
                        return wj;
                    }
                    for k in 1..l {
                        let p2 = ((2 * k + 1) as f64 * x * p1 - k as f64 * p0) / (k + 1) as f64;
                        p0 = p1;
                        p1 = p2;
                    }
                    wj * p1
                })
                .sum();
            let expect = if l == 0 { 2.0 } else { 0.0 };
            assert!((s - expect).abs() < 1e-12, "B {b} l {l}: {s}");
        }
    }
}

#[test]
fn sh_round_trip_band_limited() {
    let mut rng = Rng(1);
    for b in [8usize, 32, 64] {
        let c = random_real_coeffs(b, &mut rng);
        let grid = sh_synthesis(&c);
        let back = sh_analysis(&grid, b).unwrap();
        let err = max_diff(&c, &back);
        assert!(err < 1e-10, "B {b}: coefficient error {err:e}");
        let grid2 = sh_synthesis(&back);
        let gerr = grid.iter().zip(&grid2).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(gerr < 1e-10, "B {b}: grid error {gerr:e}");
        // Point evaluation agrees with the grid synthesis.
        for (j, k) in [(0usize, 0usize), (3, 5), (2 * b - 1, 2 * b - 1), (b, 1)] {
            let v = sh_evaluate(&c, Vec3::new(
                grid_theta(b, j).sin() * grid_phi(b, k).cos(),
                grid_theta(b, j).sin() * grid_phi(b, k).sin(),
                grid_theta(b, j).cos(),
            ));
            assert!((v - grid[j * 2 * b + k]).abs() < 1e-10);
        }
    }
}

#[test]
fn known_ylm_coefficients() {
    // f = 3 cos t + sin t cos t cos p + sin^2 t cos t sin 2p, with closed-form coefficients.
    let b = 8;
    let n = 2 * b;
    let mut grid = vec![0.0; n * n];
    for j in 0..n {
        for k in 0..n {
            let (t, p) = (grid_theta(b, j), grid_phi(b, k));
            grid[j * n + k] = 3.0 * t.cos() + t.sin() * t.cos() * p.cos() + t.sin().powi(2) * t.cos() * (2.0 * p).sin();
        }
    }
    let c = sh_analysis(&grid, b).unwrap();
    let k21 = (15.0 / (8.0 * PI)).sqrt();
    let k32 = 0.25 * (105.0 / (2.0 * PI)).sqrt();
    let mut expect = ShCoefficients::zeros(b);
    expect.coeffs[ShCoefficients::index(1, 0)] = Complex64::new(3.0 * (4.0 * PI / 3.0).sqrt(), 0.0);
    expect.coeffs[ShCoefficients::index(2, 1)] = Complex64::new(-0.5 / k21, 0.0);
    expect.coeffs[ShCoefficients::index(2, -1)] = Complex64::new(0.5 / k21, 0.0);
    expect.coeffs[ShCoefficients::index(3, 2)] = Complex64::new(0.0, -0.5 / k32);
    expect.coeffs[ShCoefficients::index(3, -2)] = Complex64::new(0.0, 0.5 / k32);
    let err = max_diff(&c, &expect);
    assert!(err < 1e-12, "coefficient error {err:e}");
}

#[test]
fn wigner_d_closed_forms_and_orthogonality() {
    for beta in [0.0, 0.3, 1.2, 2.5, PI] {
        let (c, s) = (beta.cos(), beta.sin());
        let cases = [
            (1, 1, 1, (1.0 + c) / 2.0),
            (1, 1, 0, -s / 2f64.sqrt()),
            (1, 0, 1, s / 2f64.sqrt()),
            (1, 1, -1, (1.0 - c) / 2.0),
            (1, 0, 0, c),
            (2, 0, 0, (3.0 * c * c - 1.0) / 2.0),
            (2, 2, 1, -(1.0 + c) * s / 2.0),
            (2, 1, 0, -(1.5f64).sqrt() * s * c),
            (2, 2, -2, ((1.0 - c) / 2.0).powi(2)),
        ];
        for (l, m, n, v) in cases {
            let d = wigner_d(l, m, n, beta);
            assert!((d - v).abs() < 1e-13, "d^{l}_{m}{n}({beta}) = {d}, expected {v}");
        }
    }
    for (l, beta) in [(10usize, 0.7), (63, 1.9), (127, 0.05), (127, 1.5)] {
        let d = wigner_d_matrix(l, beta);
        let n = 2 * l + 1;
        let mut worst: f64 = 0.0;
        for i in 0..n {
            for k in 0..n {
                let dot: f64 = (0..n).map(|q| d[i * n + q] * d[k * n + q]).sum();
                worst = worst.max((dot - if i == k { 1.0 } else { 0.0 }).abs());
            }
        }
        assert!(worst < 1e-10, "l {l} beta {beta}: orthogonality error {worst:e}");
    }
}

/// Brute-force correlation of band-limited functions: quadrature of f(x) g(R^T x) on a grid fine enough to be
/// exact (bandwidth 2B), with g evaluated pointwise from its coefficients.
fn brute_correlation(f: &ShCoefficients, g: &ShCoefficients, r: Mat3) -> f64 {
    let b2 = 2 * f.bandwidth;
    let n = 2 * b2;
    let w = dh_weights(b2);
    let mut total = 0.0;
    for j in 0..n {
        for k in 0..n {
            let x = Vec3::new(
                grid_theta(b2, j).sin() * grid_phi(b2, k).cos(),
                grid_theta(b2, j).sin() * grid_phi(b2, k).sin(),
                grid_theta(b2, j).cos(),
            );
            total += w[j] * (2.0 * PI / n as f64) * sh_evaluate(f, x) * sh_evaluate(g, r.transpose() * x);
        }
    }
    total
}

#[test]
fn correlation_matches_brute_force_rotation() {
    let mut rng = Rng(2);
    let b = 6;
    let f = random_real_coeffs(b, &mut rng);
    let g = random_real_coeffs(b, &mut rng);
    let grid = so3_correlation_grid(std::slice::from_ref(&f), std::slice::from_ref(&g), &Progress::none()).unwrap();
    for t in 0..6 {
        let r = rng.rotation();
        let c = correlation_at(std::slice::from_ref(&f), std::slice::from_ref(&g), r).unwrap();
        let bf = brute_correlation(&f, &g, r);
        assert!((c - bf).abs() < 1e-10 * (1.0 + bf.abs()), "trial {t}: {c} vs brute force {bf}");
        // A grid point evaluated by the FFT equals the direct evaluation.
        let (a, j, cc) = ((rng.next_u64() % 12) as usize, (rng.next_u64() % 12) as usize, (rng.next_u64() % 12) as usize);
        let rg = grid.rotation(a, j, cc);
        let direct = correlation_at(std::slice::from_ref(&f), std::slice::from_ref(&g), rg).unwrap();
        let v = grid.values[grid.index(a, j, cc)];
        assert!((v - direct).abs() < 1e-10 * (1.0 + v.abs()), "grid {v} vs direct {direct}");
    }
    // Euler round trip.
    for _ in 0..20 {
        let r = rng.rotation();
        let (a, be, c) = matrix_to_euler_zyz(r);
        assert!(rotation_angle_between(r, euler_zyz_to_matrix(a, be, c)) < 1e-7);
    }
}

fn coeffs_of_mesh(sphere: &[Vec3], faces: &[[usize; 3]], signal: &[f64], b: usize, opts: &AlignOptions) -> ShCoefficients {
    let loc = MeshLocator::new(sphere, faces);
    let grid = sample_equiangular(&loc, &[signal], b, opts.supersample).unwrap().remove(0);
    let mut c = sh_analysis(&grid, b).unwrap();
    c.remove_mean();
    c.low_pass(opts.low_pass_time);
    let n = c.norm();
    c.scale(1.0 / n);
    c
}

#[test]
fn correlation_matches_rotate_and_resample() {
    // Evaluate C(R) at a few rotations by rotating the source mesh, resampling it and taking the inner product;
    // compare with the Wigner evaluation from the unrotated coefficients. Differences come only from sampling.
    let (_, sphere, faces, signal) = bumpy_sphere(4, 9);
    let opts = AlignOptions::default();
    let b = 32;
    let f = coeffs_of_mesh(&sphere, &faces, &signal, b, &opts);
    // A different source signal (a polynomial of the target's), so the correlation is not trivially 1.
    let sq: Vec<f64> = signal.iter().map(|v| v * v + 0.3 * v).collect();
    let g = coeffs_of_mesh(&sphere, &faces, &sq, b, &opts);
    let mut rng = Rng(4);
    for _ in 0..4 {
        let r = rng.rotation();
        let rotated: Vec<Vec3> = sphere.iter().map(|p| r * *p).collect();
        let gr = coeffs_of_mesh(&rotated, &faces, &sq, b, &opts);
        let direct = f.dot(&gr).re;
        let wig = correlation_at(std::slice::from_ref(&f), std::slice::from_ref(&g), r).unwrap();
        println!("C(R): rotate-and-resample {direct:.6}, Wigner {wig:.6}");
        assert!((direct - wig).abs() < 5e-3, "resampled {direct} vs Wigner {wig}");
    }
}

fn check_recovery(b: usize, trials: usize) -> f64 {
    let (_, sphere, faces, signal) = bumpy_sphere(4, 21);
    let mut rng = Rng(77);
    let opts = AlignOptions { bandwidth: b, ..Default::default() };
    let mut worst: f64 = 0.0;
    for t in 0..trials {
        let r = rng.rotation();
        let tgt: Vec<Vec3> = sphere.iter().map(|p| r * *p).collect();
        let cands = rotation_candidates(&sphere, &faces, &signal, &tgt, &faces, &signal, &opts, &Progress::none()).unwrap();
        assert!(!cands.is_empty());
        for w in cands.windows(2) {
            assert!(w[0].correlation >= w[1].correlation);
            assert!(rotation_angle_between(w[0].rotation, w[1].rotation) > opts.min_separation_degrees.to_radians());
        }
        let err = rotation_angle_between(cands[0].rotation, r).to_degrees();
        assert!(cands[0].correlation > 0.99 && cands[0].correlation <= 1.0 + 1e-9, "correlation {}", cands[0].correlation);
        assert!(err < 1.0, "trial {t}: rotation error {err} deg");
        assert!((cands[0].rotation.determinant() - 1.0).abs() < 1e-12);
        worst = worst.max(err);
    }
    worst
}

#[test]
fn recovers_random_rotations() {
    // Bandwidth 32 (grid spacing pi/32 = 5.6 deg in alpha and gamma, 2.8 deg in beta) to keep the debug test
    // short; the bench runs the default B = 64 on 20 rotations.
    let worst = check_recovery(32, 20);
    println!("B = 32, 20 random rotations: worst error {worst:.4} deg (grid spacing 5.63 deg)");
}

#[test]
fn symmetric_signal_gives_several_candidates() {
    // A signal invariant under the rotation by pi about z: two equally good alignments.
    let (sphere, faces) = icosphere(4);
    let c1 = Vec3::new(0.8, 0.3, 0.52).normalize();
    let c2 = Vec3::new(-c1.x, -c1.y, c1.z);
    let c3 = Vec3::new(0.2, -0.9, -0.4).normalize();
    let c4 = Vec3::new(-c3.x, -c3.y, c3.z);
    let g = |p: Vec3, c: Vec3, s: f64| (-0.5 * (p.dot(c).clamp(-1.0, 1.0).acos() / s).powi(2)).exp();
    let signal: Vec<f64> = sphere.iter().map(|&p| g(p, c1, 0.4) + g(p, c2, 0.4) + 2.0 * g(p, c3, 0.6) + 2.0 * g(p, c4, 0.6)).collect();
    let r = Rng(5).rotation();
    let tgt: Vec<Vec3> = sphere.iter().map(|p| r * *p).collect();
    let opts = AlignOptions { bandwidth: 24, ..Default::default() };
    let cands = rotation_candidates(&sphere, &faces, &signal, &tgt, &faces, &signal, &opts, &Progress::none()).unwrap();
    assert!(cands.len() >= 2, "{} candidates", cands.len());
    let flip = Mat3::from_rotation_z(PI);
    let e0 = rotation_angle_between(cands[0].rotation, r).min(rotation_angle_between(cands[0].rotation, r * flip));
    let e1 = rotation_angle_between(cands[1].rotation, r).min(rotation_angle_between(cands[1].rotation, r * flip));
    assert!(e0.to_degrees() < 1.0 && e1.to_degrees() < 1.0, "errors {} {}", e0.to_degrees(), e1.to_degrees());
    assert!((cands[0].correlation - cands[1].correlation).abs() < 0.02);
}

#[test]
fn multi_channel_and_errors() {
    let (_, sphere, faces, signal) = bumpy_sphere(3, 3);
    let second: Vec<f64> = sphere.iter().map(|p| p.x * p.y + 0.5 * p.z).collect();
    let r = Rng(8).rotation();
    let tgt: Vec<Vec3> = sphere.iter().map(|p| r * *p).collect();
    let opts = AlignOptions { bandwidth: 16, ..Default::default() };
    let c = rotation_candidates_multi(&sphere, &faces, &[&signal, &second], &tgt, &faces, &[&signal, &second], &opts, &Progress::none()).unwrap();
    assert!(rotation_angle_between(c[0].rotation, r).to_degrees() < 1.0);
    let none = Progress::none();
    let short = &signal[..10];
    assert!(rotation_candidates(&sphere, &faces, short, &tgt, &faces, &signal, &opts, &none).is_err());
    let flat = vec![1.0; sphere.len()];
    assert!(rotation_candidates(&sphere, &faces, &flat, &tgt, &faces, &signal, &opts, &none).is_err());
    let mut nan = signal.clone();
    nan[3] = f64::NAN;
    assert!(rotation_candidates(&sphere, &faces, &nan, &tgt, &faces, &signal, &opts, &none).is_err());
    let bad = AlignOptions { bandwidth: 1, ..Default::default() };
    assert!(rotation_candidates(&sphere, &faces, &signal, &tgt, &faces, &signal, &bad, &none).is_err());
    assert!(rotation_candidates(&sphere, &[[0, 1, 99999]], &signal, &tgt, &faces, &signal, &opts, &none).is_err());
    let cancel = |_: &str, _: f64| false;
    assert!(matches!(
        rotation_candidates(&sphere, &faces, &signal, &tgt, &faces, &signal, &opts, &Progress::new(&cancel)),
        Err(cubecorr::Error::Cancelled)
    ));
}

#[test]
fn axis_angle_and_serialisation() {
    let axis = Vec3::new(1.0, 2.0, -0.5).normalize();
    for angle in [0.0, 0.1, 1.0, 3.0, PI] {
        let r = Mat3::from_axis_angle(axis, angle);
        let (a, t) = axis_angle(r);
        assert!((t - angle).abs() < 1e-9);
        if angle > 0.0 && angle < PI {
            assert!((a - axis).length() < 1e-9);
        }
        assert!((rotation_angle_between(Mat3::IDENTITY, r) - angle).abs() < 1e-9);
        let h = rotation_sqrt(r);
        assert!(rotation_angle_between(h * h, r) < 1e-9);
    }
    let c = RotationCandidate { rotation: Mat3::from_rotation_z(0.5), correlation: 0.75 };
    let v: serde_json::Value = serde_json::to_value(c).unwrap();
    assert!((v["rotation"][0][1].as_f64().unwrap() + 0.5f64.sin()).abs() < 1e-15, "row-major: R[0][1] = -sin");
    assert_eq!(v["correlation"].as_f64().unwrap(), 0.75);
}

/// `cubecorr align M R(M)` on a generated shape, end to end as the CLI does it: the rotated mesh is mapped to the
/// sphere again ([`cubecorr::sphere::sphere_map`], default options) and given its own HKS
/// ([`cubecorr::pipeline::hks_channels`], the 3 coarsest default times), so this checks that sphere map, HKS
/// and alignment together are rotation-equivariant. Shape: the bumpy icosphere of level 3 (642 vertices, five
/// random bumps, no symmetry); k = 100 eigenpairs and B = 32 to keep the debug test short (the bench runs the
/// defaults on real data). Bound: best candidate within 1 deg of R for 20 seeded random rotations.
///
/// Regression: the coarse log-HKS of this nearly round shape is almost symmetric, so the correlation peak is a
/// ridge; before the refinement shortened over-long Newton steps instead of dropping them (src/align/refine.rs),
/// trial 9 stopped 2.06 deg from R (grid point 6.1 deg away, B = 32).
#[test]
fn cli_path_recovers_rotations_of_a_generated_mesh() {
    use cubecorr::hks::{HksOptions, HksSolver};
    let (shape, _, faces, _) = bumpy_sphere(3, 5);
    let mesh = cubecorr::TriMesh { positions: shape, faces };
    let ho = HksOptions { k: 100, ..Default::default() };
    let prepare = |m: &cubecorr::TriMesh| {
        let sphere = cubecorr::sphere::sphere_map(m, &Default::default(), &Progress::none()).unwrap().positions;
        let solver = HksSolver::new(m, &ho, &Progress::none()).unwrap();
        let mut ch = cubecorr::pipeline::hks_channels(&solver, &ho.times);
        ch.truncate(3);
        (sphere, ch)
    };
    let (s0, c0) = prepare(&mesh);
    let opts = AlignOptions { bandwidth: 32, ..Default::default() };
    let mut rng = Rng(2024);
    let mut worst: f64 = 0.0;
    for trial in 0..20 {
        let r = rng.rotation();
        let rotated = mesh.transformed(|p| r * p);
        let (s1, c1) = prepare(&rotated);
        let a: Vec<&[f64]> = c0.iter().map(|v| v.as_slice()).collect();
        let b: Vec<&[f64]> = c1.iter().map(|v| v.as_slice()).collect();
        let cands = rotation_candidates_multi(&s0, &mesh.faces, &a, &s1, &rotated.faces, &b, &opts, &Progress::none()).unwrap();
        let err = rotation_angle_between(cands[0].rotation, r).to_degrees();
        assert!(err < 1.0, "trial {trial}: best candidate {err} deg from R (correlation {})", cands[0].correlation);
        worst = worst.max(err);
    }
    println!("sphere map + HKS + align (B = 32), 20 random rotations of a 642-vertex mesh: worst error {worst:.4} deg");
}
