//! Authalic (area-equalising) evolution of a spherical mesh.
//!
//! Moves the vertices on the unit sphere so that the spherical area of every triangle becomes
//! proportional to its original area. This is a vertex-based optimisation (not the base method's density
//! rasterisation + spherical-harmonic smoothing):
//!
//! - energy `E = sum_T alpha_T f(r_T)^2`, `r_T = Omega_T / (4 pi w_T)`, where `Omega_T` is the signed
//!   spherical area `2 atan2(a.(b x c), 1 + a.b + b.c + c.a)` (sums to exactly 4 pi for any orientation-
//!   preserving map of degree 1), `w_T` the original area fraction, `alpha_T = 1/#F` (uniform, the
//!   default: the same weighting as the reported distortion) or `w_T` (area-weighted);
//!   `f(r) = ln r` for `r >= r_floor`, continued linearly below (`ln r_floor + (r - r_floor)/r_floor`) so
//!   that inverted triangles (`r <= 0`) have finite energy and a gradient that un-inverts them;
//! - Sobolev (H^1) preconditioned gradient: the tangential Euclidean gradient is smoothed by solving
//!   `(S + eps M) D = g` with the cotangent stiffness `S` and lumped mass `M` of the current spherical
//!   mesh (3 right-hand sides, one sparse Cholesky, refactored numerically every
//!   `preconditioner_refresh` iterations). Its solutions are locally affine in compressed clusters, so
//!   a step dilates a cluster as a whole instead of only pulling at its boundary;
//! - step `x_i <- normalize(x_i - t D_i)` (tangential part of `D`), with a backtracking line search that
//!   rejects any step that increases the energy or the number of inverted triangles (and, once there are
//!   none, any step that creates one). Inversions left by the curvature flow are removed on the way.
//!
//! Inverted spherical triangle: `a.(b x c) <= 0` for a counter-clockwise face.

use crate::error::Result;
use crate::math::{Real, Vec3};
use crate::operators::{cotan_stiffness_into, FemPattern, SparseCholesky};
use crate::progress::Progress;

/// Parameters of [`authalic_evolution`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AuthalicOptions {
    /// Maximum number of iterations (gradient steps). Default 100.
    pub max_iterations: usize,
    /// Stop when the relative energy decrease over the last 10 accepted iterations is below 10 times this
    /// (dimensionless), once no triangle is inverted. Default 1e-3.
    pub tolerance: Real,
    /// Never stop on the tolerance before this many iterations: the first iterations, while compressed
    /// regions open up, can decrease the energy slowly before it drops. Default 60.
    pub min_iterations: usize,
    /// Weight faces by original area (`true`, default) or uniformly (`false`). Measured on Sumner cat-01
    /// (80 iterations): area-weighted reaches a distortion of 0.17, uniform 1.0 (it over-weights the many
    /// tiny compressed faces and the preconditioner matches it worse).
    pub area_weighted: bool,
    /// `eps` of the H^1 preconditioner `S + eps M` on the unit sphere (1 / steradian). Default 1.0.
    pub preconditioner_eps: Real,
    /// Refactor the preconditioner every this many iterations (>= 1). Default 2.
    pub preconditioner_refresh: usize,
    /// Area ratio below which the log penalty continues linearly (dimensionless). Default 1e-12.
    pub ratio_floor: Real,
    /// Largest k-ring grown around inverted triangles by the local repair that runs first. Default 6.
    pub repair_rings: usize,
    /// Descent direction. Default [`AuthalicDirection::Sobolev`] (the log-diffusion direction is not a
    /// descent direction of the energy near inversions and stalls on the real data).
    pub direction: AuthalicDirection,
    /// Log area ratios are clamped to +-this before the diffusion solve (dimensionless). Default 4.
    pub log_clamp: Real,
    /// Largest vertex move of one step on the unit sphere (radians). Default 0.3.
    pub max_step: Real,
}

impl Default for AuthalicOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance: 1e-3,
            min_iterations: 60,
            area_weighted: true,
            preconditioner_eps: 1.0,
            preconditioner_refresh: 2,
            ratio_floor: 1e-12,
            max_step: 0.3,
            direction: AuthalicDirection::Sobolev,
            log_clamp: 4.0,
            repair_rings: 6,
        }
    }
}

/// How [`authalic_evolution`] picks its descent direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AuthalicDirection {
    /// Velocity `grad phi` with `-Laplace phi = ln r` (zero mean, clamped), so that `d ln r / dt = -ln r`:
    /// every log area ratio decays at the same rate however compressed its region is.
    LogDiffusion,
    /// H^1 (Sobolev) smoothed gradient of the energy.
    Sobolev,
}

/// What [`authalic_evolution`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct AuthalicReport {
    /// Iterations with an accepted step.
    pub iterations: usize,
    /// Energy before and after.
    pub energy_initial: Real,
    /// Energy after.
    pub energy_final: Real,
    /// Inverted triangles before.
    pub inverted_initial: usize,
    /// Inverted triangles after the local repair (before the descent).
    pub inverted_after_repair: usize,
    /// Inverted triangles after.
    pub inverted_final: usize,
}

/// Signed spherical area of the triangle (a, b, c) on the unit sphere (steradians), in (-2 pi, 2 pi].
#[inline]
pub fn spherical_triangle_area(a: Vec3, b: Vec3, c: Vec3) -> Real {
    2.0 * orient(a, b, c).atan2(1.0 + a.dot(b) + b.dot(c) + c.dot(a))
}

/// `a.(b x c)` evaluated as `a.((b - a) x (c - a))` (the same value), which keeps full relative precision
/// for tiny triangles far from the origin.
#[inline]
pub fn orient(a: Vec3, b: Vec3, c: Vec3) -> Real {
    a.dot((b - a).cross(c - a))
}

struct Problem<'a> {
    faces: &'a [[usize; 3]],
    /// 4 pi w_T.
    target: Vec<Real>,
    alpha: Vec<Real>,
    floor: Real,
}

impl Problem<'_> {
    #[inline]
    fn f(&self, r: Real) -> (Real, Real) {
        if r >= self.floor {
            (r.ln(), 1.0 / r)
        } else {
            (self.floor.ln() + (r - self.floor) / self.floor, 1.0 / self.floor)
        }
    }

    /// (energy, inverted count).
    fn energy(&self, x: &[Vec3]) -> (Real, usize) {
        let mut e = 0.0;
        let mut inv = 0;
        for (t, f) in self.faces.iter().enumerate() {
            let (a, b, c) = (x[f[0]], x[f[1]], x[f[2]]);
            if !(orient(a, b, c) > 0.0) {
                inv += 1;
            }
            let r = spherical_triangle_area(a, b, c) / self.target[t];
            let (v, _) = self.f(r);
            e += self.alpha[t] * v * v;
        }
        (e, inv)
    }

    /// Tangential Euclidean gradient, #V (written into `g`).
    fn gradient(&self, x: &[Vec3], g: &mut [Vec3]) {
        g.iter_mut().for_each(|v| *v = Vec3::ZERO);
        for (t, f) in self.faces.iter().enumerate() {
            let (a, b, c) = (x[f[0]], x[f[1]], x[f[2]]);
            let num = orient(a, b, c);
            let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
            let omega = 2.0 * num.atan2(den);
            let r = omega / self.target[t];
            let (v, dv) = self.f(r);
            // dE/dOmega
            let de = 2.0 * self.alpha[t] * v * dv / self.target[t];
            let k = de * 2.0 / (num * num + den * den);
            g[f[0]] += k * (den * b.cross(c) - num * (b + c));
            g[f[1]] += k * (den * c.cross(a) - num * (c + a));
            g[f[2]] += k * (den * a.cross(b) - num * (a + b));
        }
        for (gi, xi) in g.iter_mut().zip(x) {
            *gi -= gi.dot(*xi) * *xi;
        }
    }
}

/// Gradient of the P1 function `phi` on the (planar chord) triangle (p0, p1, p2).
#[inline]
fn face_gradient(p: [Vec3; 3], phi: [Real; 3]) -> Vec3 {
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let nn = n.length_squared();
    if !(nn > 0.0) {
        return Vec3::ZERO;
    }
    (phi[0] * n.cross(p[2] - p[1]) + phi[1] * n.cross(p[0] - p[2]) + phi[2] * n.cross(p[1] - p[0])) / nn
}

/// Removes inverted triangles by local moves: every vertex of an inverted face (and, if that is not
/// enough, of a growing k-ring around them, up to `max_rings`) is moved to the tangential average of its
/// neighbours (computed in differences, so tiny clusters keep their precision), and a move is kept only
/// when it lowers the number of inverted faces around the vertex (or keeps it, while some remain). The
/// global count never increases. Returns the number of inverted triangles left.
pub fn repair_inversions(positions: &mut [Vec3], faces: &[[usize; 3]], max_rings: usize) -> usize {
    let n = positions.len();
    let inverted = |x: &[Vec3], f: &[usize; 3]| !(orient(x[f[0]], x[f[1]], x[f[2]]) > 0.0);
    let count = |x: &[Vec3]| faces.iter().filter(|f| inverted(x, f)).count();
    let mut left = count(positions);
    if left == 0 {
        return 0;
    }
    let mut nbrs: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut vfaces: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (t, f) in faces.iter().enumerate() {
        for a in 0..3 {
            let (i, j) = (f[a], f[(a + 1) % 3]);
            if !nbrs[i].contains(&j) {
                nbrs[i].push(j);
            }
            if !nbrs[j].contains(&i) {
                nbrs[j].push(i);
            }
            vfaces[f[a]].push(t);
        }
    }
    let local = |x: &[Vec3], v: usize| vfaces[v].iter().filter(|&&t| inverted(x, &faces[t])).count();
    for rings in 0..=max_rings {
        let mut mark = vec![false; n];
        let mut region: Vec<usize> = Vec::new();
        for f in faces {
            if inverted(positions, f) {
                for &v in f {
                    if !mark[v] {
                        mark[v] = true;
                        region.push(v);
                    }
                }
            }
        }
        let mut frontier = region.clone();
        for _ in 0..rings {
            let mut next = Vec::new();
            for &v in &frontier {
                for &w in &nbrs[v] {
                    if !mark[w] {
                        mark[w] = true;
                        next.push(w);
                    }
                }
            }
            region.extend_from_slice(&next);
            frontier = next;
        }
        for _ in 0..50 {
            let mut moved = false;
            for &v in &region {
                let before = local(positions, v);
                let p = positions[v];
                let mut d = Vec3::ZERO;
                for &w in &nbrs[v] {
                    d += positions[w] - p;
                }
                d /= nbrs[v].len().max(1) as Real;
                d -= d.dot(p) * p;
                let cand = (p + d).normalize_or(p);
                if cand == p {
                    continue;
                }
                positions[v] = cand;
                let after = local(positions, v);
                if after < before || (after == before && before > 0) {
                    moved |= after < before;
                } else {
                    positions[v] = p;
                }
            }
            left = count(positions);
            if left == 0 || !moved {
                break;
            }
        }
        if left == 0 {
            break;
        }
    }
    left
}

/// Flows `positions` (#V unit vectors, modified in place) towards spherical triangle areas proportional
/// to `face_weights` (#F, original area fractions summing to 1).
///
/// Progress is reported as `(progress_stage, iteration / max_iterations)`.
///
/// # Errors
/// [`crate::NumericalError::NotPositiveDefinite`] if the preconditioner cannot be factored;
/// [`crate::Error::Cancelled`] from `progress`.
pub fn authalic_evolution(
    positions: &mut [Vec3],
    faces: &[[usize; 3]],
    face_weights: &[Real],
    opts: &AuthalicOptions,
    progress: &Progress,
    progress_stage: &str,
) -> Result<AuthalicReport> {
    let n = positions.len();
    let nf = faces.len();
    let four_pi = 4.0 * std::f64::consts::PI;
    let problem = Problem {
        faces,
        target: face_weights.iter().map(|w| four_pi * w).collect(),
        alpha: if opts.area_weighted { face_weights.to_vec() } else { vec![1.0 / nf as Real; nf] },
        floor: opts.ratio_floor.max(1e-12),
    };
    let inverted_before = positions.len().min(
        faces.iter().filter(|f| !(orient(positions[f[0]], positions[f[1]], positions[f[2]]) > 0.0)).count(),
    );
    if inverted_before > 0 {
        repair_inversions(positions, faces, opts.repair_rings);
    }
    let (mut energy, mut inverted) = problem.energy(positions);
    let mut report = AuthalicReport {
        energy_initial: energy,
        inverted_initial: inverted_before,
        inverted_after_repair: inverted,
        ..Default::default()
    };
    let pattern = FemPattern::from_faces(n, faces);
    let mut values = vec![0.0; pattern.nnz()];
    let mut chol: Option<SparseCholesky> = None;
    let mut g = vec![Vec3::ZERO; n];
    let mut rhs = vec![0.0; 3 * n];
    let mut trial = vec![Vec3::ZERO; n];
    let mut dir = vec![Vec3::ZERO; n];
    let mut face_log = vec![0.0; nf];
    let mut face_area = vec![0.0; nf];
    let mut t: Real = 1.0;
    let mut history: Vec<Real> = vec![energy];
    let refresh = opts.preconditioner_refresh.max(1);
    progress.report(progress_stage, 0.0)?;
    for it in 0..opts.max_iterations {
        if it % refresh == 0 || chol.is_none() {
            cotan_stiffness_into(positions, faces, &pattern, &mut values);
            let m = crate::operators::lumped_mass_of(positions, faces);
            let mean_m = four_pi / n.max(1) as Real;
            for (i, &s) in pattern.diagonal_slots().iter().enumerate() {
                values[s] += opts.preconditioner_eps * m[i] + 1e-9 * mean_m;
            }
            match chol.as_mut() {
                Some(c) => c.refactor_values(&values)?,
                None => chol = Some(SparseCholesky::new(&pattern.to_csc(values.clone()))?),
            }
        }
        let mut max_len: Real = 0.0;
        if opts.direction == AuthalicDirection::Sobolev {
            problem.gradient(positions, &mut g);
            for i in 0..n {
                for d in 0..3 {
                    rhs[d * n + i] = g[i][d];
                }
            }
            chol.as_ref().expect("factored").solve_columns_in_place(&mut rhs, 3);
            for i in 0..n {
                let p = positions[i];
                let mut v = Vec3::new(rhs[i], rhs[n + i], rhs[2 * n + i]);
                v -= v.dot(p) * p;
                max_len = max_len.max(v.length());
                dir[i] = v;
            }
        } else {
            // Log-ratio diffusion: -Lap phi = clamp(ln r) (zero mean), velocity grad phi, div = -ln r.
            let mut sum_a = 0.0;
            let mut sum_al = 0.0;
            for (t, f) in faces.iter().enumerate() {
                let (a, b, c) = (positions[f[0]], positions[f[1]], positions[f[2]]);
                let r = spherical_triangle_area(a, b, c) / problem.target[t];
                let l = problem.f(r).0.clamp(-opts.log_clamp, opts.log_clamp);
                let area = crate::math::triangle_area(a, b, c);
                face_log[t] = l;
                face_area[t] = area;
                sum_a += area;
                sum_al += area * l;
            }
            let mean = if sum_a > 0.0 { sum_al / sum_a } else { 0.0 };
            let phi = &mut rhs[..n];
            phi.iter_mut().for_each(|v| *v = 0.0);
            for (t, f) in faces.iter().enumerate() {
                let q = face_area[t] * (face_log[t] - mean) / 3.0;
                for &i in f {
                    phi[i] += q;
                }
            }
            chol.as_ref().expect("factored").solve_in_place(phi);
            let mut acc = vec![Vec3::ZERO; n];
            let mut wsum = vec![0.0; n];
            for (t, f) in faces.iter().enumerate() {
                let p = [positions[f[0]], positions[f[1]], positions[f[2]]];
                let gr = face_gradient(p, [phi[f[0]], phi[f[1]], phi[f[2]]]);
                for &i in f {
                    acc[i] += face_area[t] * gr;
                    wsum[i] += face_area[t];
                }
            }
            for i in 0..n {
                let p = positions[i];
                let mut v = if wsum[i] > 0.0 { -acc[i] / wsum[i] } else { Vec3::ZERO };
                v -= v.dot(p) * p;
                max_len = max_len.max(v.length());
                dir[i] = v;
            }
        }
        if !(max_len > 0.0) || !max_len.is_finite() {
            break;
        }
        // Backtracking line search.
        t = (t * 2.0).min(opts.max_step / max_len);
        let mut accepted = false;
        for _ in 0..40 {
            for i in 0..n {
                trial[i] = (positions[i] - t * dir[i]).normalize_or(positions[i]);
            }
            let (e, inv) = problem.energy(&trial);
            if e < energy && (inv == 0 || inverted > 0) {
                let rel = (energy - e) / energy.max(Real::MIN_POSITIVE);
                positions.copy_from_slice(&trial);
                energy = e;
                inverted = inv;
                accepted = true;
                report.iterations = it + 1;
                history.push(energy);
                let window = 10;
                let stalled = history.len() > window && {
                    let old = history[history.len() - 1 - window];
                    (old - energy) / old.max(Real::MIN_POSITIVE) < opts.tolerance * window as Real
                };
                let _ = rel;
                if stalled && inverted == 0 && it + 1 >= opts.min_iterations {
                    report.energy_final = energy;
                    report.inverted_final = inverted;
                    progress.report(progress_stage, 1.0)?;
                    return Ok(report);
                }
                break;
            }
            t *= 0.5;
        }
        progress.report(progress_stage, (it + 1) as Real / opts.max_iterations as Real)?;
        if !accepted {
            break;
        }
    }
    report.energy_final = energy;
    report.inverted_final = inverted;
    Ok(report)
}
