//! Tests of the cube-map Horn-Schunck optical flow (kernels, cube map, registration).
//!
//! Tolerances are stated next to each assertion. Run: `cargo test --test optical_flow -- --nocapture`
//! (prints the measured figures quoted in docs/optical_flow.md).

use cubecorr::math::{triple, Vec3};
use cubecorr::optical_flow::{
    count_inverted, register, sample_cube, solve_flow, CubeMap, MeshSampler, CubeProjection, DirectionLocator, Equirect, GridKind, ImageStack, RegistrationOptions,
    SolveSettings,
};
use cubecorr::Progress;

// ---------------------------------------------------------------- helpers

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn dir(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0);
            let l = v.length();
            if l > 0.1 && l < 1.0 {
                return v / l;
            }
        }
    }
}

/// Subdivided icosahedron on the unit sphere, CCW outward.
fn icosphere(subdiv: usize) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let m = cubecorr::mesh::generate::icosphere(subdiv as u32);
    (m.positions, m.faces)
}

fn rotation(axis: Vec3, angle: f64) -> glam::DMat3 {
    glam::DMat3::from_axis_angle(axis.normalize(), angle)
}

fn exp_map(p: Vec3, v: Vec3) -> Vec3 {
    let v = v - p * p.dot(v);
    let a = v.length();
    if a < 1e-300 {
        return p;
    }
    (p * a.cos() + v * (a.sin() / a)).normalize()
}

/// Smooth non-symmetric multi-channel signal: channel k is a sum of Gaussian bumps of width sigma_k
/// (coarse to fine, like HKS times).
struct Signal {
    centres: Vec<Vec3>,
    amps: Vec<Vec<f64>>,
    sigmas: Vec<f64>,
}
impl Signal {
    fn new(seed: u64, bumps: usize, sigmas: &[f64], near: Option<(Vec3, f64)>) -> Self {
        let mut r = Rng(seed);
        let centres = (0..bumps)
            .map(|_| match near {
                None => r.dir(),
                Some((c, rad)) => loop {
                    let d = r.dir();
                    if d.angle_between(c) < rad {
                        break d;
                    }
                },
            })
            .collect();
        let amps = sigmas.iter().map(|_| (0..bumps).map(|_| 2.0 * r.next() - 1.0).collect()).collect();
        Self { centres, amps, sigmas: sigmas.to_vec() }
    }
    fn eval(&self, k: usize, x: Vec3) -> f64 {
        let s2 = self.sigmas[k] * self.sigmas[k];
        self.centres.iter().zip(&self.amps[k]).map(|(c, a)| a * (-(1.0 - x.dot(*c)) / s2).exp()).sum()
    }
    fn channels(&self, pts: &[Vec3]) -> Vec<Vec<f64>> {
        (0..self.sigmas.len()).map(|k| pts.iter().map(|p| self.eval(k, *p)).collect()).collect()
    }
}

/// A smooth curl-free tangent field: the tangential gradient of a sum of Gaussian bumps, scaled so that
/// its largest magnitude is `max_angle` radians.
struct Field {
    centres: Vec<Vec3>,
    amps: Vec<f64>,
    sigma: f64,
    scale: f64,
}
impl Field {
    fn new(seed: u64, bumps: usize, sigma: f64, max_angle: f64, near: Option<(Vec3, f64)>) -> Self {
        let mut r = Rng(seed);
        let centres: Vec<Vec3> = (0..bumps)
            .map(|_| match near {
                None => r.dir(),
                Some((c, rad)) => loop {
                    let d = r.dir();
                    if d.angle_between(c) < rad {
                        break d;
                    }
                },
            })
            .collect();
        let amps = (0..bumps).map(|_| 2.0 * r.next() - 1.0).collect();
        let mut f = Self { centres, amps, sigma, scale: 1.0 };
        let mut probe = Rng(seed ^ 0xABCDEF);
        let m = (0..20000).map(|_| f.raw(probe.dir()).length()).fold(0.0, f64::max);
        f.scale = max_angle / m;
        f
    }
    fn raw(&self, x: Vec3) -> Vec3 {
        let s2 = self.sigma * self.sigma;
        let g: Vec3 = self.centres.iter().zip(&self.amps).map(|(c, a)| *c * (a * (-(1.0 - x.dot(*c)) / s2).exp() / s2)).sum();
        g - x * x.dot(g)
    }
    fn v(&self, x: Vec3) -> Vec3 {
        self.raw(x) * self.scale
    }
    fn forward(&self, x: Vec3) -> Vec3 {
        exp_map(x, self.v(x))
    }
    fn inverse(&self, y: Vec3) -> Vec3 {
        let mut x = y;
        for _ in 0..60 {
            x = exp_map(y, -self.v(x));
        }
        x
    }
}

struct Case {
    src: (Vec<Vec3>, Vec<[usize; 3]>),
    tgt: (Vec<Vec3>, Vec<[usize; 3]>),
    src_ch: Vec<Vec<f64>>,
    tgt_ch: Vec<Vec<f64>>,
    truth: Vec<Vec3>,
}

/// Source: an icosphere carrying `signal`; target: a differently rotated icosphere carrying the signal
/// pushed forward by `field` (t(y) = s(phi^-1(y))). Truth for source vertex i: phi(x_i).
fn make_case(subdiv: usize, signal: &Signal, field: &Field) -> Case {
    let (p, f) = icosphere(subdiv);
    let rs = rotation(Vec3::new(0.3, -0.5, 0.8), 0.37);
    let rt = rotation(Vec3::new(-0.6, 0.2, 0.7), 1.13);
    let src: Vec<Vec3> = p.iter().map(|x| rs * *x).collect();
    let tgt: Vec<Vec3> = p.iter().map(|x| rt * *x).collect();
    let src_ch = signal.channels(&src);
    let pre: Vec<Vec3> = tgt.iter().map(|y| field.inverse(*y)).collect();
    let tgt_ch = signal.channels(&pre);
    let truth = src.iter().map(|x| field.forward(*x)).collect();
    Case { src: (src, f.clone()), tgt: (tgt, f), src_ch, tgt_ch, truth }
}

struct Outcome {
    err: Vec<f64>,
    init: Vec<f64>,
    src_inverted: usize,
    tgt_inverted: usize,
    residual: f64,
    initial_residual: f64,
}

fn run(case: &Case, opts: &RegistrationOptions) -> Outcome {
    let r = register(&case.src.0, &case.src.1, &case.src_ch, &case.tgt.0, &case.tgt.1, &case.tgt_ch, opts, &Progress::none()).expect("register");
    // where does the true target point phi(x_i) go under the target's motion?
    let loc = DirectionLocator::new(&case.tgt.0, &case.tgt.1);
    let err = case
        .truth
        .iter()
        .zip(&r.src_positions)
        .map(|(y, p)| {
            let (t, b) = loc.locate(&case.tgt.0, &case.tgt.1, *y).expect("locate");
            let f = case.tgt.1[t];
            let q = (r.tgt_positions[f[0]] * b[0] + r.tgt_positions[f[1]] * b[1] + r.tgt_positions[f[2]] * b[2]).normalize();
            p.angle_between(q)
        })
        .collect();
    let init = case.truth.iter().zip(&case.src.0).map(|(y, x)| x.angle_between(*y)).collect();
    Outcome { err, init, src_inverted: r.src_inverted, tgt_inverted: r.tgt_inverted, residual: r.residual, initial_residual: r.initial_residual }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}
fn maxv(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}
fn deg(x: f64) -> f64 {
    x.to_degrees()
}

fn test_opts() -> RegistrationOptions {
    RegistrationOptions { levels: vec![16, 32, 64], ..Default::default() }
}

fn standard_case() -> Case {
    let signal = Signal::new(7, 40, &[0.6, 0.4, 0.25, 0.15], None);
    let field = Field::new(11, 6, 0.7, 6f64.to_radians(), None);
    make_case(4, &signal, &field)
}

// ---------------------------------------------------------------- (a) kernels

fn pattern(k: usize, x: f64, y: f64) -> f64 {
    let (a, b) = (x / 64.0 * std::f64::consts::TAU, y / 64.0 * std::f64::consts::TAU);
    match k {
        0 => (1.3 * a + 0.4).sin() * (0.9 * b - 0.2).cos() + 0.5 * (2.1 * a + 1.7 * b).sin(),
        _ => (0.7 * a - 1.1 * b + 0.3).cos() + 0.4 * (2.6 * b + 0.5).sin() * (1.9 * a).cos(),
    }
}

#[test]
fn horn_schunck_recovers_smooth_rotation_field() {
    // flow w(x) = R (x - c) - (x - c) + t: a 3 degree rotation about the centre plus a translation.
    let n = 64u32;
    let c = 31.5;
    let th = 3f64.to_radians();
    let tr = (1.2, -0.7);
    let truth = |x: f64, y: f64| {
        let (dx, dy) = (x - c, y - c);
        (th.cos() * dx - th.sin() * dy - dx + tr.0, th.sin() * dx + th.cos() * dy - dy + tr.1)
    };
    let inv = |x: f64, y: f64| {
        // phi^-1 of x -> x + w(x): rotate back by -th about c after removing t
        let (dx, dy) = (x - tr.0 - c, y - tr.1 - c);
        (th.cos() * dx + th.sin() * dy + c, -th.sin() * dx + th.cos() * dy + c)
    };
    let mut i0 = vec![0f32; (2 * n * n) as usize];
    let mut i1 = i0.clone();
    for k in 0..2usize {
        for y in 0..n {
            for x in 0..n {
                let idx = k * (n * n) as usize + (y * n + x) as usize;
                i0[idx] = pattern(k, x as f64, y as f64) as f32;
                let (px, py) = inv(x as f64, y as f64);
                i1[idx] = pattern(k, px, py) as f32;
            }
        }
    }
    let a = ImageStack { width: n, height: n, faces: 1, channels: 2, data: i0 };
    let b = ImageStack { width: n, height: n, faces: 1, channels: 2, data: i1 };
    let s = SolveSettings { alpha2: 0.01, omega: 1.0, iterations: 300, warps: 4, pyramid_levels: 3, warp_split: 0.0 };
    let flow = solve_flow(&a, &b, &[1.0, 1.0], &s);
    let npix = (n * n) as usize;
    let (mut sum, mut mx, mut cnt, mut mag) = (0.0, 0.0f64, 0usize, 0.0);
    for y in 6..n - 6 {
        for x in 6..n - 6 {
            let idx = (y * n + x) as usize;
            let (tu, tv) = truth(x as f64, y as f64);
            let e = ((flow[idx] as f64 - tu).powi(2) + (flow[npix + idx] as f64 - tv).powi(2)).sqrt();
            sum += e;
            mx = mx.max(e);
            mag += (tu * tu + tv * tv).sqrt();
            cnt += 1;
        }
    }
    let (me, mm) = (sum / cnt as f64, mag / cnt as f64);
    println!("HS kernel: mean |w| {mm:.3} px, mean error {me:.4} px, max error {mx:.4} px (6 px border excluded)");
    assert!(me < 0.05, "mean flow error {me} px >= 0.05 px");
    assert!(mx < 0.5, "max flow error {mx} px >= 0.5 px");
}

#[test]
fn symmetric_split_gives_same_flow_for_translation() {
    // a constant translation is the same on the midway grid and the source grid
    let n = 48u32;
    let t = (0.8f64, 0.5f64);
    let mut i0 = vec![0f32; (n * n) as usize];
    let mut i1 = i0.clone();
    for y in 0..n {
        for x in 0..n {
            let idx = (y * n + x) as usize;
            i0[idx] = pattern(0, x as f64, y as f64) as f32;
            i1[idx] = pattern(0, x as f64 - t.0, y as f64 - t.1) as f32;
        }
    }
    let a = ImageStack { width: n, height: n, faces: 1, channels: 1, data: i0 };
    let b = ImageStack { width: n, height: n, faces: 1, channels: 1, data: i1 };
    let s = SolveSettings { alpha2: 0.01, omega: 1.0, iterations: 200, warps: 3, pyramid_levels: 2, warp_split: 0.5 };
    let flow = solve_flow(&a, &b, &[1.0], &s);
    let npix = (n * n) as usize;
    let idx = (24 * n + 24) as usize;
    let e = ((flow[idx] as f64 - t.0).powi(2) + (flow[npix + idx] as f64 - t.1).powi(2)).sqrt();
    println!("symmetric translation: error at centre {e:.4} px");
    assert!(e < 0.05, "error {e} px");
}

// ---------------------------------------------------------------- (b) cube map

#[test]
fn cube_map_round_trip_and_margin_consistency() {
    let mut r = Rng(3);
    for proj in [CubeProjection::EquiAngular, CubeProjection::Gnomonic] {
        let cm = CubeMap::new(64, 0.25, proj);
        let mut in_margin = 0;
        for _ in 0..20000 {
            let d = r.dir();
            let (f, x, y) = cm.locate(d);
            let back = cm.pixel_direction(f, x, y);
            assert!((back - d).length() < 1e-12, "{proj:?}: round trip error {}", (back - d).length());
            // every extended face containing d maps it back to the same direction
            for g in 0..6 {
                if let Some((gx, gy)) = cm.locate_on(g, d) {
                    let e = (cm.pixel_direction(g, gx, gy) - d).length();
                    assert!(e < 1e-12, "{proj:?}: margin of face {g} maps d to a point {e} away");
                    if g != f {
                        in_margin += 1;
                        // and the pixel lies in the margin band, outside the face proper
                        let l = cm.half_extent();
                        let k = 64.0 / (2.0 * l);
                        let (lo, hi) = ((l - 1.0) * k - 0.5, (l + 1.0) * k - 0.5);
                        assert!(gx < lo + 1e-9 || gx > hi - 1e-9 || gy < lo + 1e-9 || gy > hi - 1e-9);
                    }
                }
            }
        }
        assert!(in_margin > 1000, "margins should overlap neighbours ({in_margin})");
    }
}

#[test]
fn cube_map_jacobian_matches_finite_differences() {
    for proj in [CubeProjection::EquiAngular, CubeProjection::Gnomonic] {
        let cm = CubeMap::new(32, 0.3, proj);
        for face in 0..6 {
            for &(x, y) in &[(3.3, 7.1), (15.5, 15.5), (28.9, 1.2), (0.0, 31.0)] {
                let (jx, jy) = cm.jacobian(face, x, y);
                let h = 1e-6;
                let fx = (cm.pixel_direction(face, x + h, y) - cm.pixel_direction(face, x - h, y)) / (2.0 * h);
                let fy = (cm.pixel_direction(face, x, y + h) - cm.pixel_direction(face, x, y - h)) / (2.0 * h);
                assert!((jx - fx).length() < 1e-7 * fx.length().max(1e-3), "{proj:?} face {face}");
                assert!((jy - fy).length() < 1e-7 * fy.length().max(1e-3), "{proj:?} face {face}");
            }
        }
    }
    let e = Equirect::new(64, 32);
    let (jx, jy) = e.jacobian(10.2, 7.7);
    let h = 1e-6;
    let fx = (e.pixel_direction(10.2 + h, 7.7) - e.pixel_direction(10.2 - h, 7.7)) / (2.0 * h);
    let fy = (e.pixel_direction(10.2, 7.7 + h) - e.pixel_direction(10.2, 7.7 - h)) / (2.0 * h);
    assert!((jx - fx).length() < 1e-7 && (jy - fy).length() < 1e-7);
    let (x, y) = e.locate(Vec3::new(0.3, -0.4, 0.5));
    assert!((e.pixel_direction(x, y) - Vec3::new(0.3, -0.4, 0.5).normalize()).length() < 1e-12);
}

#[test]
fn cube_map_area_distortion() {
    // ratio of the largest to the smallest pixel solid angle on the face proper
    for (proj, lo, hi) in [(CubeProjection::EquiAngular, 1.3, 1.5), (CubeProjection::Gnomonic, 4.8, 5.3)] {
        let cm = CubeMap::new(200, 0.0, proj);
        let (mut mn, mut mx) = (f64::MAX, 0.0f64);
        for y in 0..200 {
            for x in 0..200 {
                let (jx, jy) = cm.jacobian(0, x as f64, y as f64);
                let a = jx.cross(jy).length();
                mn = mn.min(a);
                mx = mx.max(a);
            }
        }
        println!("{proj:?}: area distortion {:.3}", mx / mn);
        assert!(mx / mn > lo && mx / mn < hi, "{proj:?}: {}", mx / mn);
    }
}

// ---------------------------------------------------------------- (c) registration

#[test]
fn registration_recovers_known_warp() {
    let case = standard_case();
    let o = run(&case, &test_opts());
    let (m0, e, emax) = (mean(&o.init), mean(&o.err), maxv(&o.err));
    println!(
        "cube registration: initial mean {:.3} deg (max {:.3}), final mean {:.3} deg, max {:.3} deg; residual {:.4} -> {:.4}; inverted {} / {}",
        deg(m0), deg(maxv(&o.init)), deg(e), deg(emax), o.initial_residual, o.residual, o.src_inverted, o.tgt_inverted
    );
    assert!(e < 0.1 * m0, "mean error {} deg not < 10% of the initial {} deg", deg(e), deg(m0));
    assert!(emax < 0.5 * maxv(&o.init), "max error {} deg", deg(emax));
    assert_eq!(o.src_inverted + o.tgt_inverted, 0, "inverted triangles");
    assert!(o.residual < 0.2 * o.initial_residual);
}

#[test]
fn identical_inputs_give_identity() {
    let (p, f) = icosphere(4);
    let signal = Signal::new(5, 40, &[0.6, 0.3, 0.15], None);
    let ch = signal.channels(&p);
    let r = register(&p, &f, &ch, &p, &f, &ch, &test_opts(), &Progress::none()).unwrap();
    let mx = p.iter().zip(&r.src_positions).map(|(a, b)| a.angle_between(*b)).fold(0.0, f64::max);
    let mt = p.iter().zip(&r.tgt_positions).map(|(a, b)| a.angle_between(*b)).fold(0.0, f64::max);
    println!("identity: max source motion {:.2e} deg, target {:.2e} deg, residual {:.2e}", deg(mx), deg(mt), r.residual);
    assert!(deg(mx) < 0.01 && deg(mt) < 0.01, "identity moved points by {} / {} deg", deg(mx), deg(mt));
    assert_eq!(count_inverted(&r.src_positions, &f), 0);
}

#[test]
fn cube_beats_equirect_near_the_pole() {
    // signal and warp concentrated around the north pole (the equirect grid's singularity)
    let pole = Vec3::Z;
    let signal = Signal::new(21, 60, &[0.5, 0.3, 0.2, 0.12], None);
    let field = Field::new(23, 4, 0.35, 6f64.to_radians(), Some((pole, 0.3)));
    let case = make_case(4, &signal, &field);
    let polar: Vec<usize> = (0..case.src.0.len()).filter(|&i| case.src.0[i].z.clamp(-1.0, 1.0).acos() < std::f64::consts::PI / 10.0).collect();
    let pick = |v: &[f64]| polar.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let cube = run(&case, &test_opts());
    let equi = run(&case, &RegistrationOptions { grid: GridKind::Equirect, ..test_opts() });
    let (ci, ce, ee) = (mean(&pick(&cube.init)), mean(&pick(&cube.err)), mean(&pick(&equi.err)));
    println!(
        "pole ({} vertices, theta < 18 deg): initial {:.3} deg, cube {:.3} deg (max {:.3}), equirect {:.3} deg (max {:.3}); all vertices cube {:.3} equirect {:.3}",
        polar.len(), deg(ci), deg(ce), deg(maxv(&pick(&cube.err))), deg(ee), deg(maxv(&pick(&equi.err))), deg(mean(&cube.err)), deg(mean(&equi.err))
    );
    assert!(ce <= ee * 1.05, "cube {} deg worse than equirect {} deg at the pole", deg(ce), deg(ee));
    assert!(ce < 0.3 * ci);
    assert_eq!(cube.src_inverted + cube.tgt_inverted, 0);
}

/// The largest difference between `sampler`'s rasterised cube images and its point-located samples at every
/// pixel direction of `cube`.
fn raster_against_point_location(sampler: &MeshSampler, cube: &CubeMap) -> f32 {
    let raster = sampler.rasterize_cube(cube);
    let direct = sample_cube(cube, sampler.channels(), |d, out| sampler.sample(d, out));
    raster.data.iter().zip(&direct.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max)
}

#[test]
fn rasterised_cube_sampling_matches_point_location() {
    // a jittered icosphere (irregular triangles crossing cube edges and corners) with 3 channels
    let (mut p, f) = icosphere(3);
    let mut rng = Rng(99);
    for q in p.iter_mut() {
        *q = (*q + rng.dir() * 0.02).normalize();
    }
    let ch: Vec<Vec<f64>> = (0..3).map(|k| p.iter().map(|q| (q.x * (k + 1) as f64).sin() + q.y * q.z).collect()).collect();
    let (off, sc) = (vec![0.0; 3], vec![1.0; 3]);
    let sampler = MeshSampler::new(&p, &f, &ch, &off, &sc);
    for projection in [CubeProjection::EquiAngular, CubeProjection::Gnomonic] {
        let cube = CubeMap::new(24, 0.25, projection);
        let worst = raster_against_point_location(&sampler, &cube);
        // same triangle and barycentrics up to f32 rounding (1e-5 on values of order 1)
        assert!(worst < 1e-5, "{projection:?}: rasterised and point-located samples differ by {worst}");
    }
}

#[test]
fn rasterised_cube_sampling_of_coarse_meshes_matches_point_location() {
    // an icosahedron and its first subdivision: triangles 30-60 degrees wide, so that some pixels lie in
    // triangles reaching past a face's horizon, which the rasteriser leaves to point location through an
    // index of only their bins; those pixels must get the whole index's answers
    for subdiv in [0, 1] {
        let (p, f) = icosphere(subdiv);
        let ch: Vec<Vec<f64>> = (0..2).map(|k| p.iter().map(|q| q.x + (k + 1) as f64 * q.y * q.z).collect()).collect();
        let sampler = MeshSampler::new(&p, &f, &ch, &[0.0; 2], &[1.0; 2]);
        let cube = CubeMap::new(16, 0.25, CubeProjection::EquiAngular);
        // the pixels left to point location: inside a triangle with a corner past 87 degrees from the
        // face's normal (the direction of its centre pixel, s = t = 0)
        let mut left = 0;
        for face in 0..6 {
            let normal = cube.pixel_direction(face, 7.5, 7.5);
            for (x, y) in (0..16).flat_map(|y| (0..16).map(move |x| (x as f64, y as f64))) {
                let d = cube.pixel_direction(face, x, y);
                let inside = |t: &[usize; 3]| {
                    let l = [triple(d, p[t[1]], p[t[2]]), triple(d, p[t[2]], p[t[0]]), triple(d, p[t[0]], p[t[1]])];
                    l.iter().all(|&v| v >= 0.0) || l.iter().all(|&v| v <= 0.0)
                };
                let beyond = |t: &[usize; 3]| t.iter().any(|&v| p[v].dot(normal) <= 0.05);
                left += usize::from(f.iter().any(|t| inside(t) && t.iter().map(|&v| p[v].dot(d)).sum::<f64>() > 0.0 && beyond(t)));
            }
        }
        assert!(left > 0, "subdivision {subdiv}: no pixel is left to point location");
        let worst = raster_against_point_location(&sampler, &cube);
        assert!(worst < 1e-5, "subdivision {subdiv}: rasterised and point-located samples differ by {worst}");
    }
}

#[test]
fn the_locator_of_some_directions_answers_them_as_the_whole_one() {
    // a jittered icosphere whose triangles fall in many bins; an index of only the bins of 30 directions
    let mut rng = Rng(11);
    let (mut p, f) = icosphere(4);
    for q in p.iter_mut() {
        *q = (*q + rng.dir() * 0.01).normalize();
    }
    let whole = DirectionLocator::new(&p, &f);
    let directions: Vec<Vec3> = (0..30).map(|_| rng.dir()).collect();
    let some = DirectionLocator::for_directions(&p, &f, &directions);
    assert_ne!(some, whole, "the index of 30 directions' bins should leave most bins empty");
    for &d in &directions {
        let (a, b) = (whole.locate(&p, &f, d), some.locate(&p, &f, d));
        assert!(a.is_some());
        assert_eq!(a, b, "direction {d:?}");
    }
}

#[test]
fn invalid_inputs_are_errors() {
    let (p, f) = icosphere(1);
    let ch = vec![vec![0.0; p.len()]];
    let bad_ch = vec![vec![0.0; p.len() - 1]];
    let o = RegistrationOptions::default();
    assert!(register(&p, &f, &bad_ch, &p, &f, &ch, &o, &Progress::none()).is_err());
    assert!(register(&p, &[[0, 1, 999]], &ch, &p, &f, &ch, &o, &Progress::none()).is_err());
    assert!(register(&p, &f, &ch, &p, &f, &ch, &RegistrationOptions { levels: vec![], ..Default::default() }, &Progress::none()).is_err());
    assert!(register(&p, &f, &ch, &p, &f, &ch, &RegistrationOptions { margin: 0.7, ..Default::default() }, &Progress::none()).is_err());
    let cancel = |_: &str, _: f64| false;
    assert!(matches!(
        register(&p, &f, &ch, &p, &f, &ch, &o, &Progress::new(&cancel)),
        Err(cubecorr::Error::Cancelled)
    ));
}

/// Measurement of the open choices (not an assertion test): `cargo test --test optical_flow sweep -- --ignored --nocapture`.
#[test]
#[ignore]
fn sweep_choices() {
    let std_case = standard_case();
    let pole = Vec3::Z;
    let signal = Signal::new(21, 60, &[0.5, 0.3, 0.2, 0.12], None);
    let field = Field::new(23, 4, 0.35, 6f64.to_radians(), Some((pole, 0.3)));
    let pole_case = make_case(4, &signal, &field);
    let polar: Vec<usize> = (0..pole_case.src.0.len()).filter(|&i| pole_case.src.0[i].z.acos() < std::f64::consts::PI / 10.0).collect();
    // edge/corner vertices of the cube: max(|s|,|t|) > 0.9 on the owner face
    let cm = CubeMap::new(64, 0.0, CubeProjection::EquiAngular);
    let edge: Vec<usize> = (0..std_case.src.0.len())
        .filter(|&i| {
            let d = std_case.src.0[i];
            let f = cubecorr::optical_flow::owner_face(d);
            let (s, t) = cm.face_coords(f, d).unwrap();
            s.abs().max(t.abs()) > 0.9
        })
        .collect();
    let base = test_opts();
    let mut configs: Vec<(String, RegistrationOptions)> = vec![("default".into(), base.clone())];
    configs.push(("gnomonic".into(), RegistrationOptions { projection: CubeProjection::Gnomonic, ..base.clone() }));
    configs.push(("equirect".into(), RegistrationOptions { grid: GridKind::Equirect, ..base.clone() }));
    configs.push(("equirect 2:1".into(), RegistrationOptions { grid: GridKind::Equirect, equirect_aspect: 2, ..base.clone() }));
    for m in [0.05, 0.1, 0.4] {
        configs.push((format!("margin {m}"), RegistrationOptions { margin: m, blend: base.blend.min(m), ..base.clone() }));
    }
    for b in [0.0, 0.05, 0.2] {
        configs.push((format!("blend {b}"), RegistrationOptions { blend: b, ..base.clone() }));
    }
    configs.push(("one-sided".into(), RegistrationOptions { symmetric: false, ..base.clone() }));
    for a in [0.15, 0.3, 1.0, 2.0] {
        configs.push((format!("alpha {a}"), RegistrationOptions { alpha: vec![a], ..base.clone() }));
    }
    configs.push(("alpha 1/0.5/0.25".into(), RegistrationOptions { alpha: vec![1.0, 0.5, 0.25], ..base.clone() }));
    configs.push(("alpha 0.25/0.5/1".into(), RegistrationOptions { alpha: vec![0.25, 0.5, 1.0], ..base.clone() }));
    configs.push(("pyramid 1".into(), RegistrationOptions { pyramid_levels: 1, ..base.clone() }));
    configs.push(("pyramid 3".into(), RegistrationOptions { pyramid_levels: 3, ..base.clone() }));
    configs.push(("iter 50".into(), RegistrationOptions { iterations: 50, ..base.clone() }));
    configs.push(("warps 1".into(), RegistrationOptions { warps: 1, ..base.clone() }));
    configs.push(("max_step 0.5".into(), RegistrationOptions { max_step: 0.5, ..base.clone() }));
    configs.push(("max_step 3".into(), RegistrationOptions { max_step: 3.0, ..base.clone() }));
    configs.push(("solves 3".into(), RegistrationOptions { solves_per_level: 3, ..base.clone() }));
    configs.push(("levels +128".into(), RegistrationOptions { levels: vec![16, 32, 64, 128], ..base.clone() }));
    println!("| config | std mean deg | std max deg | std cube-edge mean deg | pole-region mean deg | pole max deg | residual | inverted |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, o) in &configs {
        let a = run(&std_case, o);
        let b = run(&pole_case, o);
        let pick = |v: &[f64], idx: &[usize]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
        println!(
            "| {name} | {:.4} | {:.3} | {:.4} | {:.4} | {:.3} | {:.2e} | {} |",
            deg(mean(&a.err)), deg(maxv(&a.err)), deg(mean(&pick(&a.err, &edge))), deg(mean(&pick(&b.err, &polar))),
            deg(maxv(&pick(&b.err, &polar))), a.residual, a.src_inverted + a.tgt_inverted + b.src_inverted + b.tgt_inverted
        );
    }
    println!("initial: std mean {:.3} deg max {:.3}; pole-region mean {:.3}", deg(mean(&run(&std_case, &RegistrationOptions { solves_per_level: 0, ..base.clone() }).init)), deg(maxv(&std_case.truth.iter().zip(&std_case.src.0).map(|(a, b)| a.angle_between(*b)).collect::<Vec<_>>())), deg(mean(&pick_init(&pole_case, &polar))));
}

fn pick_init(c: &Case, idx: &[usize]) -> Vec<f64> {
    idx.iter().map(|&i| c.src.0[i].angle_between(c.truth[i])).collect()
}

#[test]
fn the_locator_built_in_parallel_is_the_one_built_on_one_thread() {
    // a jittered fine icosphere (triangles in many bins, crossing cube edges) and a coarse one (triangles
    // wider than the 0.25 rad of the binned ones): the same bins, lists and wide triangles, so every query
    // gives the same triangle
    let mut rng = Rng(7);
    for subdiv in [1, 4] {
        let (mut p, f) = icosphere(subdiv);
        for q in p.iter_mut() {
            *q = (*q + rng.dir() * 0.01).normalize();
        }
        let (one, many) = (DirectionLocator::new(&p, &f), DirectionLocator::new_parallel(&p, &f));
        assert_eq!(one, many, "subdivision {subdiv}");
        for _ in 0..200 {
            let d = rng.dir();
            assert_eq!(one.locate(&p, &f, d), many.locate(&p, &f, d));
        }
    }
}
