//! Local refinement of a rotation: maximise the correlation evaluated directly from the spherical harmonic
//! coefficients ([`super::so3_correlation::correlation_at`]) over a neighbourhood of the rotation manifold.
//!
//! Parametrisation: `R(w) = exp([w]_x) R0` with a rotation vector `w` (radians). Each iteration evaluates the
//! correlation on the 19-point stencil `{0, +-h e_i, +-h e_i +-h e_j}`, fits the quadratic model by central
//! differences (gradient and full Hessian), and takes the Newton step when the Hessian is negative definite and
//! the step improves on every stencil point, shortened to length `2h` (the trust radius) when it is longer;
//! otherwise it moves to the best stencil point. The step `h` shrinks by 4 after a successful unshortened
//! Newton step, stays after a shortened one and halves when nothing improves; it stops below `h_min`.

use glam::DQuat;

use super::so3_correlation::CorrelationEvaluator;
use crate::math::{Mat3, Vec3};

/// `exp([w]_x) r`.
pub(crate) fn perturb(r: Mat3, w: Vec3) -> Mat3 {
    Mat3::from_quat(DQuat::from_scaled_axis(w)) * r
}

pub(crate) struct Refiner {
    pub evaluator: CorrelationEvaluator,
    pub evaluations: usize,
}

impl Refiner {
    pub fn eval(&mut self, r: Mat3) -> f64 {
        self.evaluations += 1;
        self.evaluator.evaluate(r)
    }

    /// Refines `r0` (correlation `c0`) starting with step `h0` (radians) until the step is below `h_min`
    /// or `max_iterations` stencils were evaluated. Returns the rotation and its correlation.
    pub fn refine(&mut self, r0: Mat3, c0: f64, h0: f64, h_min: f64, max_iterations: usize) -> (Mat3, f64) {
        let (mut r, mut c) = (r0, c0);
        let mut h = h0;
        let e = [Vec3::X, Vec3::Y, Vec3::Z];
        for _ in 0..max_iterations {
            if h < h_min {
                break;
            }
            let mut best = (c, Vec3::ZERO);
            let mut plus = [0.0; 3];
            let mut minus = [0.0; 3];
            for i in 0..3 {
                plus[i] = self.eval(perturb(r, h * e[i]));
                minus[i] = self.eval(perturb(r, -h * e[i]));
                for (v, w) in [(plus[i], h * e[i]), (minus[i], -h * e[i])] {
                    if v > best.0 {
                        best = (v, w);
                    }
                }
            }
            let mut hess = [[0.0; 3]; 3];
            let mut grad = [0.0; 3];
            for i in 0..3 {
                grad[i] = (plus[i] - minus[i]) / (2.0 * h);
                hess[i][i] = (plus[i] - 2.0 * c + minus[i]) / (h * h);
            }
            for i in 0..3 {
                for j in i + 1..3 {
                    let mut vals = [0.0; 4];
                    for (k, (si, sj)) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)].iter().enumerate() {
                        let w = h * (si * e[i] + sj * e[j]);
                        vals[k] = self.eval(perturb(r, w));
                        if vals[k] > best.0 {
                            best = (vals[k], w);
                        }
                    }
                    let hij = (vals[0] - vals[1] - vals[2] + vals[3]) / (4.0 * h * h);
                    hess[i][j] = hij;
                    hess[j][i] = hij;
                }
            }
            let hm = Mat3::from_cols_array_2d(&hess); // symmetric, so row/column order does not matter
            let negdef = hess[0][0] < 0.0 && (hess[0][0] * hess[1][1] - hess[0][1] * hess[1][0]) > 0.0 && hm.determinant() < 0.0;
            let mut newton_ok = false;
            let mut clipped = false;
            if negdef {
                let mut step = -(hm.inverse() * Vec3::from_array(grad));
                // Trust radius 2h: a longer Newton step is shortened along its direction, not dropped. On a
                // ridge (strongly anisotropic peak, e.g. a nearly symmetric signal) the Newton direction runs
                // along the ridge while the axis-aligned stencil points barely improve; dropping the step
                // made the search crawl and stop degrees short of the maximum.
                let len = step.length();
                if len > 2.0 * h {
                    step *= 2.0 * h / len;
                    clipped = true;
                }
                if step.is_finite() {
                    let rn = perturb(r, step);
                    let cn = self.eval(rn);
                    if cn >= best.0 {
                        best = (cn, step);
                        newton_ok = true;
                    }
                }
            }
            if best.0 > c {
                r = perturb(r, best.1);
                c = best.0;
                if newton_ok && !clipped {
                    h *= 0.25;
                }
            } else {
                h *= 0.5;
            }
        }
        (r, c)
    }
}
