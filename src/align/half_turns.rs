//! Half-turn rotation candidates: the front-to-back flips that the SO(3) correlation does not offer.
//!
//! A body's half turn about its long axis (front onto back, toes onto heels) is nearly an isometry, and the
//! heat kernel signature is intrinsic, so the HKS correlation over SO(3) often has one peak that covers both
//! the right rotation and its half turn, and offers only one of them. On TOSCA-5k the three wrong global
//! matches with a single alignment candidate (cat10 -> cat9, victoria1 -> victoria7, victoria21 ->
//! victoria4) were each 177-180 deg from the rotation that best carries the ground truth
//! (docs/registration.md section 15).
//!
//! The turns offered here are about the principal axes of the target sphere weighted by one signal (the
//! finest HKS channel, large at the extremities): on the victoria pairs the needed turn was within 8 deg of
//! the axis of the largest eigenvalue, on cat10 -> cat9 within 18 deg of the middle one. Which candidate is
//! right is left to the selection ([`crate::pipeline::SelectionCriterion::RefinedCurvature`], extrinsic).

use super::{rotation_angle_between, RotationCandidate};
use crate::math::{Mat3, Vec3};
use crate::operators::eigen::symmetric_eigen;

/// Principal axes of `sum_i (w_i - mean w) x_i x_i^T` over points `x_i` (unit sphere positions, one per
/// vertex) with weights `w_i` (one per point; only the common prefix is used). Returns the eigenvalues in
/// ascending order and the unit axes in the same order (signs arbitrary). Empty or non-finite input gives
/// the coordinate axes with zero eigenvalues.
pub fn weighted_principal_axes(points: &[Vec3], weights: &[f64]) -> ([f64; 3], [Vec3; 3]) {
    let n = points.len().min(weights.len());
    let fallback = ([0.0; 3], [Vec3::X, Vec3::Y, Vec3::Z]);
    if n == 0 {
        return fallback;
    }
    let mean = weights[..n].iter().sum::<f64>() / n as f64;
    let mut m = [0.0f64; 9];
    for (p, w) in points[..n].iter().zip(&weights[..n]) {
        let q = [p.x, p.y, p.z];
        for i in 0..3 {
            for j in 0..3 {
                m[3 * i + j] += (w - mean) * q[i] * q[j];
            }
        }
    }
    match symmetric_eigen(&m, 3) {
        Ok((values, vectors)) => {
            let axis = |k: usize| Vec3::new(vectors[3 * k], vectors[3 * k + 1], vectors[3 * k + 2]).normalize();
            ([values[0], values[1], values[2]], [axis(0), axis(1), axis(2)])
        }
        Err(_) => fallback,
    }
}

/// The rotation by 180 deg about the unit axis `v`: `2 v v^T - I`.
pub fn half_turn(v: Vec3) -> Mat3 {
    Mat3::from_cols(2.0 * v.x * v - Vec3::X, 2.0 * v.y * v - Vec3::Y, 2.0 * v.z * v - Vec3::Z)
}

/// Up to three more candidates: `best` followed by the half turn about each weighted principal axis of the
/// target sphere (`H R`, so the turn acts in the target's frame), in ascending order of eigenvalue, leaving
/// out any within `min_separation_degrees` of a candidate in `existing` or of one already added. Their
/// `correlation` is `NaN` (not computed: they are not correlation peaks).
pub fn half_turn_candidates(
    best: &RotationCandidate,
    existing: &[RotationCandidate],
    tgt_sphere: &[Vec3],
    tgt_signal: &[f64],
    min_separation_degrees: f64,
) -> Vec<RotationCandidate> {
    turned_candidates(best, existing, tgt_sphere, tgt_signal, min_separation_degrees, |v| vec![half_turn(v)])
}

/// Up to six more candidates: `best` turned by +90 and by -90 deg about each weighted principal axis of the
/// target sphere (`Q R`, in the target's frame), in ascending order of eigenvalue, + before -, leaving out any
/// within `min_separation_degrees` of a candidate in `existing` or of one already added. For the turns about
/// a body's long axis that neither the SO(3) correlation nor [`half_turn_candidates`] offers: on TOSCA-5k
/// michael11 -> michael16 every alignment candidate and half turn is a wrong match, and the rotation that
/// best carries the ground truth is 94 deg from the best candidate about the first axis (docs/registration.md
/// section 29). Their `correlation` is `NaN`.
pub fn quarter_turn_candidates(
    best: &RotationCandidate,
    existing: &[RotationCandidate],
    tgt_sphere: &[Vec3],
    tgt_signal: &[f64],
    min_separation_degrees: f64,
) -> Vec<RotationCandidate> {
    let quarter = std::f64::consts::FRAC_PI_2;
    turned_candidates(best, existing, tgt_sphere, tgt_signal, min_separation_degrees, |v| {
        vec![Mat3::from_axis_angle(v, quarter), Mat3::from_axis_angle(v, -quarter)]
    })
}

/// `best` turned by each of `turns_about(axis)` (in the target's frame: `T R`) about each weighted principal
/// axis of the target sphere in ascending order of eigenvalue, leaving out any turn within
/// `min_separation_degrees` of a candidate in `existing` or of one already added; `correlation` `NaN`.
fn turned_candidates(
    best: &RotationCandidate,
    existing: &[RotationCandidate],
    tgt_sphere: &[Vec3],
    tgt_signal: &[f64],
    min_separation_degrees: f64,
    turns_about: impl Fn(Vec3) -> Vec<Mat3>,
) -> Vec<RotationCandidate> {
    let (_, axes) = weighted_principal_axes(tgt_sphere, tgt_signal);
    let min_sep = min_separation_degrees.to_radians();
    let mut added: Vec<RotationCandidate> = Vec::new();
    for v in axes {
        for turn in turns_about(v) {
            let rotation = turn * best.rotation;
            let close = existing.iter().chain(added.iter()).any(|c| rotation_angle_between(c.rotation, rotation) <= min_sep);
            if !close {
                added.push(RotationCandidate { rotation, correlation: f64::NAN });
            }
        }
    }
    added
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::axis_angle;

    #[test]
    fn half_turn_is_a_proper_rotation_by_180_degrees_about_its_axis() {
        let v = Vec3::new(0.3, -0.5, 0.8).normalize();
        let h = half_turn(v);
        assert!((h.determinant() - 1.0).abs() < 1e-12);
        assert!((h * h.transpose() - Mat3::IDENTITY).to_cols_array().iter().all(|x| x.abs() < 1e-12));
        assert!((h * v - v).length() < 1e-12);
        let (axis, angle) = axis_angle(h);
        assert!((angle.to_degrees() - 180.0).abs() < 1e-6);
        assert!(axis.dot(v).abs() > 1.0 - 1e-9);
    }

    #[test]
    fn principal_axes_follow_where_the_weight_lies() {
        // evenly spread points (Fibonacci sphere), weight concentrated near the poles of an axis a: the
        // largest eigenvalue's axis is a
        let a = Vec3::new(1.0, 2.0, -1.0).normalize();
        let n = 4000;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let points: Vec<Vec3> = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                Vec3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        let weights: Vec<f64> = points.iter().map(|p| 1.0 + 3.0 * p.dot(a).powi(4)).collect();
        let (values, axes) = weighted_principal_axes(&points, &weights);
        assert!(values[0] <= values[1] && values[1] <= values[2]);
        assert!(axes[2].dot(a).abs() > 0.999, "largest axis {:?} vs {:?}", axes[2], a);
    }

    #[test]
    fn quarter_turns_turn_the_best_by_90_degrees_about_each_axis_in_the_target_frame() {
        let best = RotationCandidate { rotation: Mat3::from_rotation_z(0.4) * Mat3::from_rotation_x(1.1), correlation: 0.9 };
        // weights along x, then y, then z, so the axes come out as z, y, x (ascending eigenvalue)
        let points = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let weights = [3.0, 3.0, 2.0, 2.0, 1.0, 1.0];
        let turns = quarter_turn_candidates(&best, &[best], &points, &weights, 15.0);
        assert_eq!(turns.len(), 6);
        for (k, axis) in [Vec3::Z, Vec3::Z, Vec3::Y, Vec3::Y, Vec3::X, Vec3::X].into_iter().enumerate() {
            let q = turns[k].rotation * best.rotation.transpose();
            let (a, angle) = axis_angle(q);
            assert!((angle.to_degrees() - 90.0).abs() < 1e-6, "turn {k}: {} deg", angle.to_degrees());
            // the turn's axis is the principal axis (the sign of an eigenvector is free)
            assert!(a.dot(axis).abs() > 1.0 - 1e-9, "turn {k}: axis {a:?}");
            assert!(turns[k].correlation.is_nan());
        }
        // every turn is a proper rotation and the pairs + / - are 180 deg apart
        for pair in turns.chunks(2) {
            assert!((pair[0].rotation.determinant() - 1.0).abs() < 1e-12);
            assert!((rotation_angle_between(pair[0].rotation, pair[1].rotation).to_degrees() - 180.0).abs() < 1e-6);
        }
        // an existing candidate 5 deg from the +90 deg turn about z hides that one only
        let near = RotationCandidate { rotation: Mat3::from_rotation_x(5f64.to_radians()) * Mat3::from_rotation_z(std::f64::consts::FRAC_PI_2) * best.rotation, correlation: 0.8 };
        let fewer = quarter_turn_candidates(&best, &[best, near], &points, &weights, 15.0);
        assert_eq!(fewer.len(), 5);
        assert!(fewer.iter().all(|c| rotation_angle_between(c.rotation, near.rotation).to_degrees() > 15.0));
    }

    #[test]
    fn candidates_near_existing_ones_are_left_out() {
        let best = RotationCandidate { rotation: Mat3::IDENTITY, correlation: 0.9 };
        let mut points = Vec::new();
        let mut weights = Vec::new();
        for (k, p) in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z].into_iter().enumerate() {
            points.push(p);
            weights.push([3.0, 3.0, 2.0, 2.0, 1.0, 1.0][k]);
        }
        let all = half_turn_candidates(&best, &[best], &points, &weights, 15.0);
        assert_eq!(all.len(), 3);
        assert!(all.iter().all(|c| c.correlation.is_nan()));
        // an existing candidate 5 deg from the half turn about x hides it
        let near = RotationCandidate { rotation: Mat3::from_rotation_y(5f64.to_radians()) * half_turn(Vec3::X), correlation: 0.8 };
        let some = half_turn_candidates(&best, &[best, near], &points, &weights, 15.0);
        assert_eq!(some.len(), 2);
        assert!(some.iter().all(|c| rotation_angle_between(c.rotation, half_turn(Vec3::X)) > 15f64.to_radians()));
    }
}
