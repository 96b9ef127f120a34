//! Rotational alignment of two spherical parameterisations over SO(3) (METHOD.md stage 5).
//!
//! Pipeline of [`rotation_candidates`]:
//! 1. [`sampling`]: each per-vertex signal is sampled on the equiangular `2B x 2B` grid by locating the grid
//!    directions on the spherical mesh (exact nearest point, barycentric interpolation), with `s x s`
//!    supersampling per pixel (`AlignOptions::supersample`) as an approximate area average;
//! 2. [`spherical_harmonics`]: forward transform (Driscoll-Healy), mean removed (`f_00 = 0`), heat-kernel
//!    low-pass `exp(-t l (l+1))` (`AlignOptions::low_pass_time`), each channel scaled to unit L2 norm;
//! 3. [`so3_correlation`]: `C(R) = (1/K) sum_k int tgt_k(x) src_k(R^{-1} x) dA` on the `(2B)^3` ZYZ Euler grid
//!    via Wigner-d recurrences and 2-D FFTs (SOFT). With unit-norm channels `C` is in `[-1, 1]`, 1 = perfect;
//! 4. candidates: grid local maxima (26-neighbourhood, periodic in alpha and gamma) with `C >= threshold * C_best`,
//!    taken greedily best first if their rotation angle to every kept one exceeds `min_separation_degrees`;
//! 5. [`refine`]: each candidate is refined by Newton steps on finite-difference quadratic fits of `C`
//!    evaluated exactly from the coefficients at continuous rotations; candidates are then re-checked for
//!    separation and threshold and sorted best first.
//!
//! Convention: a candidate's `rotation` `R` maps the source sphere onto the target, `target(x) ~ source(R^T x)`,
//! i.e. apply `R` to the source sphere's positions. Only proper rotations (no reflections).
//!
//! Grid spacing at bandwidth `B`: `pi / B` radians in alpha and gamma (2.81 deg at B = 64) and `pi / (2B)` in
//! beta; the refined result is typically within 0.05 deg on exactly rotated copies (see `tests/align.rs`,
//! `benches/align.rs`).
//!
//! # References
//! P. J. Kostelec, D. N. Rockmore, "FFTs on the rotation group", J. Fourier Anal. Appl. 14 (2008);
//! J. R. Driscoll, D. M. Healy, Adv. Appl. Math. 15 (1994); Lee & Kazhdan, CGF 38(5) 2019 (stage defaults).

pub mod half_turns;
pub mod least_squares;
pub mod refine;
pub mod sampling;
pub mod so3_correlation;
pub mod spherical_harmonics;
pub mod wigner;

pub use half_turns::{half_turn, half_turn_candidates, quarter_turn_candidates, weighted_principal_axes};
pub use least_squares::least_squares_rotation;

pub use sampling::sample_equiangular;
pub use so3_correlation::{correlation_at, CorrelationEvaluator, euler_zyz_to_matrix, matrix_to_euler_zyz, so3_correlation_grid, So3Grid};
pub use spherical_harmonics::{
    dh_weights, grid_phi, grid_theta, normalized_legendre, sh_analysis, sh_evaluate, sh_synthesis, ShCoefficients,
};
pub use wigner::{wigner_d, wigner_d_matrix};

use glam::DQuat;
use serde::ser::SerializeStruct;

use crate::math::{Mat3, Vec3};
use crate::nearest_point::MeshLocator;
use crate::{Error, Progress, Result};

/// Refinement stops when the stencil step falls below this (radians, 1e-4 rad = 0.0057 deg).
const REFINE_MIN_STEP: f64 = 1e-4;
/// Most refinement iterations (19 to 20 correlation evaluations each) per candidate.
const REFINE_MAX_ITERATIONS: usize = 10;

/// Options of [`rotation_candidates`].
#[derive(Clone, Debug, PartialEq)]
pub struct AlignOptions {
    /// Spherical-harmonic bandwidth `B` (degrees `l < B`); the signal grid is `2B x 2B`, the Euler grid
    /// `(2B)^3`. Default 64 (the base method's). Allowed 2..=128 (memory: `8 (2B)^3` bytes for the grid,
    /// 16 MiB at 64, 128 MiB at 128).
    pub bandwidth: usize,
    /// Most candidates returned. Default 4.
    pub max_candidates: usize,
    /// Keep candidates whose correlation is at least this fraction of the best one's. Default 0.9.
    pub relative_threshold: f64,
    /// Two candidates must differ by more than this rotation angle (degrees). Default 15.
    pub min_separation_degrees: f64,
    /// Refine each candidate below the grid spacing. Default true.
    pub refine: bool,
    /// Sub-samples per pixel side when sampling the signals (1 = pixel centres). Default 2.
    pub supersample: usize,
    /// Heat-kernel low-pass time `t`: coefficients are multiplied by `exp(-t l (l+1))` (unit sphere). Default
    /// 2.5e-4 (factor 0.37 at l = 63); 0 disables it.
    pub low_pass_time: f64,
}

impl Default for AlignOptions {
    fn default() -> Self {
        AlignOptions {
            bandwidth: 64,
            max_candidates: 4,
            relative_threshold: 0.9,
            min_separation_degrees: 15.0,
            refine: true,
            supersample: 2,
            low_pass_time: 2.5e-4,
        }
    }
}

/// One rotation aligning the source sphere with the target sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotationCandidate {
    /// Maps the source sphere onto the target: `target(x) ~ source(R^T x)`, i.e. apply `R` to source positions.
    /// Serialised as a row-major `[[f64; 3]; 3]`.
    pub rotation: Mat3,
    /// Normalised correlation in `[-1, 1]` (mean removed, unit-norm channels); 1 = perfect.
    pub correlation: f64,
}

impl serde::Serialize for RotationCandidate {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        let rows: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|k| self.rotation.col(k)[i]));
        let mut s = serializer.serialize_struct("RotationCandidate", 2)?;
        s.serialize_field("rotation", &rows)?;
        s.serialize_field("correlation", &self.correlation)?;
        s.end()
    }
}

/// Axis (unit vector) and angle in `[0, pi]` (radians) of a rotation matrix. The identity gives `(X, 0)`.
pub fn axis_angle(r: Mat3) -> (Vec3, f64) {
    let mut q = DQuat::from_mat3(&r).normalize();
    if q.w < 0.0 {
        q = -q;
    }
    let v = Vec3::new(q.x, q.y, q.z);
    let s = v.length();
    let angle = 2.0 * s.atan2(q.w);
    if s > 0.0 {
        (v / s, angle)
    } else {
        (Vec3::X, 0.0)
    }
}

/// Rotation angle of `a^T b` in radians, `[0, pi]`: the geodesic distance between `a` and `b` on SO(3).
pub fn rotation_angle_between(a: Mat3, b: Mat3) -> f64 {
    axis_angle(a.transpose() * b).1
}

/// The rotation by the same axis and half the angle (`R^(1/2)`, for symmetric alignment).
pub fn rotation_sqrt(r: Mat3) -> Mat3 {
    let (axis, angle) = axis_angle(r);
    Mat3::from_axis_angle(axis, 0.5 * angle)
}

/// Up to `max_candidates` rotations aligning a source sphere to a target sphere by one per-vertex signal,
/// best first.
///
/// `src_sphere`: #Vs unit-sphere positions; `src_faces`: #Fs triangles; `src_signal`: #Vs values; likewise for
/// the target. See the module docs for the method and [`RotationCandidate`] for the convention.
///
/// # Errors
/// [`crate::MeshError`] for an empty mesh, bad face index or non-finite position; [`Error::InvalidOption`] for
/// a signal of the wrong length, a non-finite or constant signal, or options out of range;
/// [`Error::Cancelled`] from `progress`.
#[allow(clippy::too_many_arguments)]
pub fn rotation_candidates(
    src_sphere: &[Vec3],
    src_faces: &[[usize; 3]],
    src_signal: &[f64],
    tgt_sphere: &[Vec3],
    tgt_faces: &[[usize; 3]],
    tgt_signal: &[f64],
    opts: &AlignOptions,
    progress: &Progress,
) -> Result<Vec<RotationCandidate>> {
    rotation_candidates_multi(src_sphere, src_faces, &[src_signal], tgt_sphere, tgt_faces, &[tgt_signal], opts, progress)
}

/// Multi-channel [`rotation_candidates`]: `src_signals[k]` and `tgt_signals[k]` (each #V values) are one
/// channel (e.g. one HKS time); each channel is normalised to unit norm and the correlations are averaged.
///
/// # Errors
/// As [`rotation_candidates`]; also [`Error::InvalidOption`] when the channel counts differ or are zero.
#[allow(clippy::too_many_arguments)]
pub fn rotation_candidates_multi(
    src_sphere: &[Vec3],
    src_faces: &[[usize; 3]],
    src_signals: &[&[f64]],
    tgt_sphere: &[Vec3],
    tgt_faces: &[[usize; 3]],
    tgt_signals: &[&[f64]],
    opts: &AlignOptions,
    progress: &Progress,
) -> Result<Vec<RotationCandidate>> {
    check_options(opts)?;
    if src_signals.is_empty() || src_signals.len() != tgt_signals.len() {
        return Err(Error::InvalidOption {
            name: "signals",
            message: format!("need the same non-zero number of channels, got {} and {}", src_signals.len(), tgt_signals.len()),
        });
    }
    for (name, sig) in src_signals.iter().map(|s| ("src_signal", s)).chain(tgt_signals.iter().map(|s| ("tgt_signal", s))) {
        if let Some(i) = sig.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidOption { name, message: format!("value {i} is not finite") });
        }
    }
    progress.report("align: sampling", 0.0)?;
    // both shapes at once natively (each is computed alone: the same values either way)
    let (src, tgt) = crate::parallel::both(
        || signal_coefficients(src_sphere, src_faces, src_signals, opts, "src_signal"),
        || signal_coefficients(tgt_sphere, tgt_faces, tgt_signals, opts, "tgt_signal"),
    );
    let (src, tgt) = (src?, tgt?);
    progress.report("align: sampling", 1.0)?;
    candidates_from_coefficients(&tgt, &src, opts, progress)
}

fn check_options(opts: &AlignOptions) -> Result<()> {
    let bad = |name, message: &str| Err(Error::InvalidOption { name, message: message.into() });
    if !(2..=128).contains(&opts.bandwidth) {
        return bad("bandwidth", "must be in 2..=128");
    }
    if opts.max_candidates == 0 {
        return bad("max_candidates", "must be at least 1");
    }
    if !(opts.relative_threshold.is_finite() && opts.relative_threshold <= 1.0) {
        return bad("relative_threshold", "must be a finite number <= 1");
    }
    if !(opts.min_separation_degrees.is_finite() && opts.min_separation_degrees >= 0.0) {
        return bad("min_separation_degrees", "must be finite and >= 0");
    }
    if opts.supersample == 0 || opts.supersample > 8 {
        return bad("supersample", "must be in 1..=8");
    }
    if !(opts.low_pass_time.is_finite() && opts.low_pass_time >= 0.0) {
        return bad("low_pass_time", "must be finite and >= 0");
    }
    Ok(())
}

/// Samples, transforms, removes the mean, low-passes and normalises each channel.
fn signal_coefficients(
    sphere: &[Vec3],
    faces: &[[usize; 3]],
    signals: &[&[f64]],
    opts: &AlignOptions,
    name: &'static str,
) -> Result<Vec<ShCoefficients>> {
    let locator = MeshLocator::try_new(sphere, faces)?;
    let grids = sample_equiangular(&locator, signals, opts.bandwidth, opts.supersample)?;
    let mut out = Vec::with_capacity(grids.len());
    for (k, grid) in grids.iter().enumerate() {
        let mut c = sh_analysis(grid, opts.bandwidth)?;
        c.remove_mean();
        c.low_pass(opts.low_pass_time);
        let norm = c.norm();
        let scale = grid.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if norm.is_nan() || norm <= 1e-12 * scale.max(f64::MIN_POSITIVE) {
            return Err(Error::InvalidOption {
                name,
                message: format!("channel {k} is constant on the sphere (nothing to align)"),
            });
        }
        c.scale(1.0 / norm);
        out.push(c);
    }
    Ok(out)
}

/// Candidates from prepared coefficients: `f` = target channels, `g` = source channels (unit norm each).
fn candidates_from_coefficients(
    f: &[ShCoefficients],
    g: &[ShCoefficients],
    opts: &AlignOptions,
    progress: &Progress,
) -> Result<Vec<RotationCandidate>> {
    let k = f.len() as f64;
    let grid = so3_correlation_grid(f, g, progress)?;
    let n = grid.size();
    let best = grid.values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let cut = if best > 0.0 { opts.relative_threshold * best } else { best };
    // Local maxima above the cut.
    let mut peaks: Vec<(f64, usize)> = Vec::new();
    for (i, &v) in grid.values.iter().enumerate() {
        if v < cut {
            continue;
        }
        let (a, j, c) = grid.unindex(i);
        let mut is_max = true;
        'nb: for dj in -1i64..=1 {
            let jj = j as i64 + dj;
            if jj < 0 || jj >= n as i64 {
                continue;
            }
            for dc in -1i64..=1 {
                for da in -1i64..=1 {
                    if dj == 0 && dc == 0 && da == 0 {
                        continue;
                    }
                    let aa = (a as i64 + da).rem_euclid(n as i64) as usize;
                    let cc = (c as i64 + dc).rem_euclid(n as i64) as usize;
                    let w = grid.values[grid.index(aa, jj as usize, cc)];
                    // Strict on one side so plateaus keep exactly one point.
                    if w > v || (w == v && grid.index(aa, jj as usize, cc) < i) {
                        is_max = false;
                        break 'nb;
                    }
                }
            }
        }
        if is_max {
            peaks.push((v, i));
        }
    }
    peaks.sort_by(|x, y| y.0.total_cmp(&x.0));
    let sep = opts.min_separation_degrees.to_radians();
    let mut chosen: Vec<RotationCandidate> = Vec::new();
    for &(v, i) in &peaks {
        let (a, j, c) = grid.unindex(i);
        let r = grid.rotation(a, j, c);
        if chosen.iter().all(|q| rotation_angle_between(q.rotation, r) > sep) {
            chosen.push(RotationCandidate { rotation: r, correlation: v / k });
            if chosen.len() >= opts.max_candidates {
                break;
            }
        }
    }
    if opts.refine {
        let mut refiner = refine::Refiner { evaluator: so3_correlation::CorrelationEvaluator::new(f, g)?, evaluations: 0 };
        let h0 = 0.5 * std::f64::consts::PI / grid.bandwidth as f64;
        let total = chosen.len();
        for (idx, cand) in chosen.iter_mut().enumerate() {
            progress.report("align: refine", idx as f64 / total as f64)?;
            let (r, c) = refiner.refine(cand.rotation, cand.correlation * k, h0, REFINE_MIN_STEP, REFINE_MAX_ITERATIONS);
            *cand = RotationCandidate { rotation: orthonormalize(r), correlation: c / k };
        }
        progress.report("align: refine", 1.0)?;
        chosen.sort_by(|x, y| y.correlation.total_cmp(&x.correlation));
        let best = chosen.first().map(|c| c.correlation).unwrap_or(0.0);
        let cut = if best > 0.0 { opts.relative_threshold * best } else { best };
        let mut kept: Vec<RotationCandidate> = Vec::new();
        for c in chosen {
            if c.correlation >= cut && kept.iter().all(|q| rotation_angle_between(q.rotation, c.rotation) > sep) {
                kept.push(c);
            }
        }
        chosen = kept;
    }
    Ok(chosen)
}

/// Nearest rotation (via the quaternion) to remove rounding drift.
fn orthonormalize(r: Mat3) -> Mat3 {
    Mat3::from_quat(DQuat::from_mat3(&r).normalize())
}
