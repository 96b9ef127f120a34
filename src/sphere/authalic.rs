//! Authalic (area-equalising) evolution of a spherical mesh.
//!
//! Moves the vertices on the unit sphere so that the spherical area of every triangle becomes
//! proportional to its original area. This is a vertex-based optimisation (not the base method's density
//! rasterisation + spherical-harmonic smoothing):
//!
//! - energy `E = sum_T alpha_T ln(r_T)^2`, `r_T = Omega_T / (4 pi w_T)`, where `Omega_T` is the signed
//!   spherical area `2 atan2(a.(b x c), 1 + a.b + b.c + c.a)` (sums to exactly 4 pi for any orientation-
//!   preserving map of degree 1), `w_T` the original area fraction, `alpha_T = w_T` (area-weighted, the
//!   default) or `1/#F`; `E = +inf` when a face is inverted (a barrier: the log is scale-invariant, so
//!   regions compressed by e^-40 get the same relative push as mildly compressed ones);
//! - Sobolev (H^1) preconditioned gradient: the tangential Euclidean gradient is smoothed by solving
//!   `(S + eps M) D = g` with the cotangent stiffness `S` and lumped mass `M` of the current spherical
//!   mesh (3 right-hand sides, one sparse Cholesky, refactored numerically every
//!   `preconditioner_refresh` iterations). Its solutions are locally affine in compressed clusters, so
//!   a step dilates a cluster as a whole instead of only pulling at its boundary;
//! - L-BFGS with that preconditioner as initial inverse Hessian; step `x_i <- normalize(x_i + t d_i)`
//!   along the tangential direction, with a backtracking line search. The energy is infinite for an
//!   inverted face, so no accepted step inverts one; inversions left by the curvature flow are removed
//!   first by [`super::untangle::untangle`].
//!
//! Inverted spherical triangle: `a.(b x c) <= 0` for a counter-clockwise face.

use crate::error::Result;
use crate::math::{Real, Vec3};
use crate::operators::{cotan_stiffness_into, FemPattern, SparseCholesky};
use crate::progress::Progress;

/// Parameters of [`authalic_evolution`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct AuthalicOptions {
    /// Maximum number of iterations (descent steps). Default 800: most meshes stop at `distortion_target`
    /// in 100-300; TOSCA victoria24 needs 534 (at 300 it stopped at distortion 0.595).
    pub max_iterations: usize,
    /// Stop when the relative energy decrease over the last 10 iterations is below this
    /// (dimensionless). Default 1e-3.
    pub tolerance: Real,
    /// Also stop once the energy (area-weighted mean of `ln(r)^2`) is below this (dimensionless).
    /// Default 1e-3 (an area-weighted RMS log ratio of 0.03).
    pub energy_target: Real,
    /// Also stop once the area distortion (unweighted standard deviation over faces of `ln r_T`, the figure
    /// [`super::area_distortion`] reports) is below this (dimensionless). Default 0.2: half the reference
    /// implementation's 0.39 on Sumner cat-01, reached in well under the iteration budget on all the test
    /// data; 0 disables.
    pub distortion_target: Real,
    /// Weight faces by original area (`true`, default) or uniformly (`false`). Measured on Sumner cat-01:
    /// area-weighted reaches the lower (unweighted) distortion; uniform over-weights the many tiny
    /// compressed faces.
    pub area_weighted: bool,
    /// `eps` of the H^1 preconditioner `S + eps M` on the unit sphere (1 / steradian). Default 1.0.
    pub preconditioner_eps: Real,
    /// Refactor the preconditioner every this many iterations (>= 1). Default 8 (same distortion as 4 on
    /// the test data, fewer factorisations).
    pub preconditioner_refresh: usize,
    /// Number of (s, y) pairs of the L-BFGS memory; 0 gives preconditioned gradient descent. Default 0
    /// (measured: L-BFGS with this preconditioner reached a 10-20x higher distortion than plain
    /// preconditioned descent in the same 300 iterations, see docs/sphere_map.md).
    pub memory: usize,
    /// Largest vertex move of one step on the unit sphere (radians). Default 0.3.
    pub max_step: Real,
    /// Largest ring count grown around a cluster of inverted triangles by the untangler
    /// ([`super::untangle::untangle`]) that runs first. Default 40.
    pub untangle_rings: usize,
}

impl Default for AuthalicOptions {
    fn default() -> Self {
        Self {
            max_iterations: 800,
            tolerance: 1e-3,
            energy_target: 1e-3,
            distortion_target: 0.2,
            area_weighted: true,
            preconditioner_eps: 1.0,
            preconditioner_refresh: 8,
            memory: 0,
            max_step: 0.3,
            untangle_rings: 40,
        }
    }
}

/// What [`authalic_evolution`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct AuthalicReport {
    /// Iterations with an accepted step.
    pub iterations: usize,
    /// Energy before (after untangling).
    pub energy_initial: Real,
    /// Energy after.
    pub energy_final: Real,
    /// Inverted triangles before.
    pub inverted_initial: usize,
    /// Patches re-embedded by the untangler.
    pub untangle_patches: usize,
    /// Inverted triangles after (always 0 on success).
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
}

/// What one energy evaluation knows of a face and the gradient needs again: `num = a.(b x c)`
/// ([`orient`]), `den = 1 + a.b + b.c + c.a`, the spherical area `omega = 2 atan2(num, den)` and
/// `l = ln(omega / 4 pi w_T)`. Kept so that the gradient at an accepted step does not evaluate the
/// arctangent and logarithm of every face again (the same values).
#[derive(Debug, Clone, Copy, Default)]
struct FaceTerms {
    num: Real,
    den: Real,
    omega: Real,
    l: Real,
}

impl Problem<'_> {
    /// (energy `sum alpha_T ln(r_T)^2`, unweighted standard deviation of `ln r_T` over faces = the reported
    /// area distortion); both infinite when a face is inverted or degenerate. Writes each face's
    /// [`FaceTerms`] into `terms` (#F), complete only when the energy is finite.
    fn energy_and_spread(&self, x: &[Vec3], terms: &mut [FaceTerms]) -> (Real, Real) {
        let mut e = 0.0;
        let (mut s1, mut s2) = (0.0, 0.0);
        for ((t, f), slot) in self.faces.iter().enumerate().zip(terms.iter_mut()) {
            let (a, b, c) = (x[f[0]], x[f[1]], x[f[2]]);
            let num = orient(a, b, c);
            if !(num > 0.0) {
                return (Real::INFINITY, Real::INFINITY);
            }
            let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
            let omega = 2.0 * num.atan2(den);
            let l = (omega / self.target[t]).ln();
            *slot = FaceTerms { num, den, omega, l };
            e += self.alpha[t] * l * l;
            s1 += l;
            s2 += l * l;
        }
        let nf = self.faces.len().max(1) as Real;
        let mean = s1 / nf;
        (e, (s2 / nf - mean * mean).max(0.0).sqrt())
    }

    /// Tangential Euclidean gradient, #V (written into `g`), at `x`, whose faces' `terms` (#F) the last
    /// [`Problem::energy_and_spread`] of `x` wrote (with a finite energy: `x` is inversion-free).
    fn gradient(&self, x: &[Vec3], terms: &[FaceTerms], g: &mut [Vec3]) {
        g.iter_mut().for_each(|v| *v = Vec3::ZERO);
        for ((t, f), &FaceTerms { num, den, omega, l }) in self.faces.iter().enumerate().zip(terms) {
            let (a, b, c) = (x[f[0]], x[f[1]], x[f[2]]);
            let (ab, bc, ca) = (b - a, c - b, a - c);
            // dE/dOmega = 2 alpha l / Omega; dOmega/dnum = 2 den / (num^2 + den^2), etc.
            let de = 2.0 * self.alpha[t] * l / omega;
            let k = de * 2.0 / (num * num + den * den);
            // b x c = b x (c - b) etc., evaluated from differences for precision on tiny faces.
            g[f[0]] += k * (den * b.cross(bc) - num * (b + c));
            g[f[1]] += k * (den * c.cross(ca) - num * (c + a));
            g[f[2]] += k * (den * a.cross(ab) - num * (a + b));
        }
        for (gi, xi) in g.iter_mut().zip(x) {
            *gi -= gi.dot(*xi) * *xi;
        }
    }
}

/// Clamps vector lengths of `dir` to 10x their 99th percentile; updates `max_len`.
fn clamp_outliers(dir: &mut [Vec3], max_len: &mut Real) {
    let mut lens: Vec<Real> = dir.iter().map(|d| d.length()).collect();
    if lens.is_empty() {
        return;
    }
    let k = (lens.len() * 99 / 100).min(lens.len() - 1);
    let (_, q, _) = lens.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    let cap = 10.0 * *q;
    if !(cap > 0.0) || !(*max_len > cap) {
        return;
    }
    for d in dir.iter_mut() {
        let l = d.length();
        if l > cap {
            *d *= cap / l;
        }
    }
    *max_len = cap;
}

fn dot3(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum()
}

/// Flows `positions` (#V unit vectors, modified in place) towards spherical triangle areas proportional
/// to `face_weights` (#F, original area fractions summing to 1).
///
/// First removes inverted triangles with [`super::untangle::untangle`] (weights from `original`, #V input
/// positions). Then minimises `E = sum_T alpha_T ln(r_T)^2` (`r_T = Omega_T / (4 pi w_T)`, `Omega_T` the
/// spherical area, `alpha_T = w_T` or `1/#F`) by L-BFGS whose initial inverse Hessian is the H^1
/// preconditioner `(S + eps M)^-1` of the current spherical mesh (cotangent stiffness and lumped mass,
/// refactored every `preconditioner_refresh` iterations), steps `x_i <- normalize(x_i + t d_i)` along the
/// tangential direction, and a backtracking (Armijo) line search. `E` is infinite for an inverted face,
/// so no accepted step ever inverts one: the result is inversion-free.
///
/// Progress is reported as `(progress_stage, iteration / max_iterations)`.
///
/// # Errors
/// [`crate::NumericalError::InvertedRemain`] when inverted triangles cannot be untangled;
/// [`crate::NumericalError::NotPositiveDefinite`] if a system cannot be factored;
/// [`crate::Error::Cancelled`] from `progress`.
pub fn authalic_evolution(
    positions: &mut [Vec3],
    faces: &[[usize; 3]],
    face_weights: &[Real],
    original: &[Vec3],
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
    };
    progress.report(progress_stage, 0.0)?;
    let un = super::untangle::untangle(positions, faces, original, opts.untangle_rings)?;
    // each face's terms of the last energy evaluation, for the gradient at an accepted step
    let mut terms = vec![FaceTerms::default(); nf];
    let (mut energy, mut spread) = problem.energy_and_spread(positions, &mut terms);
    let mut report = AuthalicReport {
        energy_initial: energy,
        inverted_initial: un.inverted_initial,
        untangle_patches: un.patches,
        ..Default::default()
    };
    if !energy.is_finite() {
        return Err(crate::NumericalError::Diverged {
            stage: "authalic evolution",
            message: "degenerate spherical triangles after untangling".into(),
        }
        .into());
    }
    let pattern = FemPattern::from_faces(n, faces);
    let mut values = vec![0.0; pattern.nnz()];
    let mut chol: Option<SparseCholesky> = None;
    let mut g = vec![Vec3::ZERO; n];
    let mut g_new = vec![Vec3::ZERO; n];
    let mut rhs = vec![0.0; 3 * n];
    let mut trial = vec![Vec3::ZERO; n];
    let mut dir = vec![Vec3::ZERO; n];
    let mut s_hist: Vec<Vec<Vec3>> = Vec::new();
    let mut y_hist: Vec<Vec<Vec3>> = Vec::new();
    let mut rho_hist: Vec<Real> = Vec::new();
    let mut history: Vec<Real> = vec![energy];
    let refresh = opts.preconditioner_refresh.max(1);
    let mean_m = four_pi / n.max(1) as Real;
    problem.gradient(positions, &terms, &mut g);
    let mut t_prev = Real::INFINITY;
    for it in 0..opts.max_iterations {
        if energy < opts.energy_target || spread < opts.distortion_target {
            break;
        }
        if it % refresh == 0 || chol.is_none() {
            cotan_stiffness_into(positions, faces, &pattern, &mut values);
            let m = crate::operators::lumped_mass_of(positions, faces);
            for (i, &s) in pattern.diagonal_slots().iter().enumerate() {
                values[s] += opts.preconditioner_eps * m[i] + 1e-9 * mean_m;
            }
            match chol.as_mut() {
                Some(c) => c.refactor_values(&values)?,
                None => chol = Some(SparseCholesky::new(&pattern.to_csc(values.clone()))?),
            }
        }
        let precondition = |v: &mut [Vec3], rhs: &mut [Real]| {
            for i in 0..n {
                for d in 0..3 {
                    rhs[d * n + i] = v[i][d];
                }
            }
            chol.as_ref().expect("factored").solve_columns_in_place(rhs, 3);
            for i in 0..n {
                v[i] = Vec3::new(rhs[i], rhs[n + i], rhs[2 * n + i]);
            }
        };
        // L-BFGS two-loop recursion: dir = -H g.
        dir.copy_from_slice(&g);
        let k = s_hist.len();
        let mut alphas = vec![0.0; k];
        for j in (0..k).rev() {
            let a = rho_hist[j] * dot3(&s_hist[j], &dir);
            alphas[j] = a;
            for (d, y) in dir.iter_mut().zip(&y_hist[j]) {
                *d -= a * *y;
            }
        }
        precondition(&mut dir, &mut rhs);
        if k > 0 {
            // Scale the preconditioner by s.y / y.P^-1 y of the newest pair.
            let mut py = y_hist[k - 1].clone();
            precondition(&mut py, &mut rhs);
            let yy = dot3(&y_hist[k - 1], &py);
            if yy > 0.0 {
                let gamma = 1.0 / (rho_hist[k - 1] * yy);
                dir.iter_mut().for_each(|d| *d *= gamma);
            }
        }
        for j in 0..k {
            let b = rho_hist[j] * dot3(&y_hist[j], &dir);
            for (d, s) in dir.iter_mut().zip(&s_hist[j]) {
                *d += (alphas[j] - b) * *s;
            }
        }
        let mut max_len: Real = 0.0;
        for i in 0..n {
            let p = positions[i];
            let mut v = -dir[i];
            v -= v.dot(p) * p;
            max_len = max_len.max(v.length());
            dir[i] = v;
        }
        // Per-vertex cap: lengths above 10x the 99th percentile (round-off dominated, on faces compressed
        // to the precision limit) are clamped so they do not dictate the step of every other vertex.
        clamp_outliers(&mut dir, &mut max_len);
        let mut slope = dot3(&g, &dir);
        if !(slope < 0.0) {
            // Not a descent direction: restart from the preconditioned gradient.
            s_hist.clear();
            y_hist.clear();
            rho_hist.clear();
            dir.copy_from_slice(&g);
            precondition(&mut dir, &mut rhs);
            max_len = 0.0;
            for i in 0..n {
                let p = positions[i];
                let mut v = -dir[i];
                v -= v.dot(p) * p;
                max_len = max_len.max(v.length());
                dir[i] = v;
            }
            clamp_outliers(&mut dir, &mut max_len);
            slope = dot3(&g, &dir);
        }
        if !(max_len > 0.0) || !max_len.is_finite() || !(slope < 0.0) {
            break;
        }
        let cap = opts.max_step / max_len;
        let mut t: Real = if k == 0 { (2.0 * t_prev).min(cap) } else { cap.min(1.0) };
        let mut accepted = false;
        for _ in 0..50 {
            for i in 0..n {
                trial[i] = (positions[i] + t * dir[i]).normalize_or(positions[i]);
            }
            let (e, sd) = problem.energy_and_spread(&trial, &mut terms);
            if e <= energy + 1e-4 * t * slope && e < energy {
                spread = sd;
                problem.gradient(&trial, &terms, &mut g_new);
                let mut s: Vec<Vec3> = (0..n).map(|i| trial[i] - positions[i]).collect();
                let mut y: Vec<Vec3> = (0..n).map(|i| g_new[i] - g[i]).collect();
                // Transport into the new tangent planes (projection).
                for i in 0..n {
                    let p = trial[i];
                    let (si, yi) = (s[i], y[i]);
                    s[i] = si - si.dot(p) * p;
                    y[i] = yi - yi.dot(p) * p;
                }
                let sy = dot3(&s, &y);
                if opts.memory > 0 && sy > 1e-12 * dot3(&s, &s).sqrt() * dot3(&y, &y).sqrt() {
                    if s_hist.len() == opts.memory {
                        s_hist.remove(0);
                        y_hist.remove(0);
                        rho_hist.remove(0);
                    }
                    s_hist.push(s);
                    y_hist.push(y);
                    rho_hist.push(1.0 / sy);
                }
                positions.copy_from_slice(&trial);
                std::mem::swap(&mut g, &mut g_new);
                energy = e;
                t_prev = t;
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        progress.report(progress_stage, (it + 1) as Real / opts.max_iterations.max(1) as Real)?;
        if !accepted {
            if s_hist.is_empty() {
                break;
            }
            s_hist.clear();
            y_hist.clear();
            rho_hist.clear();
            continue;
        }
        report.iterations += 1;
        history.push(energy);
        let window = 10;
        if history.len() > window {
            let old = history[history.len() - 1 - window];
            if (old - energy) / old.max(Real::MIN_POSITIVE) < opts.tolerance {
                break;
            }
        }
    }
    report.energy_final = energy;
    report.inverted_final = faces.iter().filter(|f| !(orient(positions[f[0]], positions[f[1]], positions[f[2]]) > 0.0)).count();
    progress.report(progress_stage, 1.0)?;
    Ok(report)
}
