//! Choosing between rotation candidates: by how well the registered maps carry a shape's extremities (head,
//! hands, feet, tail tips: the few most prominent maxima of a heat kernel signature channel) onto the other
//! shape's extremities ([`extremity_mismatch`]), by the geodesic distortion of the maps
//! ([`DistortionProbe`]), and by how well they carry a per-vertex signal such as the signed mean curvature
//! ([`signal_correlation`], the pipeline's default since docs/registration.md section 14).
//!
//! Why: a human body is nearly symmetric under a half turn about its vertical axis (front to back together
//! with left to right; a proper rotation, so the sphere maps cannot rule it out). On such pairs the
//! alignment returns both the right rotation and that half turn, with correlations within 2%, and after
//! registration the half turn often has the *smaller* signal residual: the base method's choice picked it on
//! TOSCA david0 -> david1 and michael13 -> michael18 (mean NGE 0.36 and 0.38 instead of 0.084 and 0.067).
//! The half turn cannot carry the feet (toes forward) and the face onto their counterparts, so the
//! extremities of its map land farther from the other shape's extremities. docs/registration.md section 6
//! has the measurements behind this criterion and the decision rule of the pipeline.
//!
//! Conventions: extremities are vertex indices; distances are Euclidean on the mesh, divided by the square
//! root of that mesh's area (dimensionless, like the NGE).

use crate::error::Result;
use crate::eval::HeatGeodesics;
use crate::math::{Real, Vec3};
use crate::nearest_point::MeshLocator;
use crate::TriMesh;

/// Radius, in units of sqrt(mesh area), within which an extremity is the largest signal value (0.25).
/// Measured on TOSCA humans: 4-5 extremities (head, hands, feet) at this radius; 13-15 (every finger-sized
/// bump) at 0.1, where the criterion stops telling the candidates apart.
pub const EXTREMITY_RADIUS: Real = 0.25;

/// The vertices where `signal` (#V) is strictly the largest value within Euclidean distance `radius` (model
/// units), in increasing index order. Ties keep the lower index. Non-finite values are never extremities.
///
/// Cost: one pass over the edges to find the 1-ring maxima, then one pass over the vertices per 1-ring
/// maximum (there are few).
pub fn signal_extremities(mesh: &TriMesh, signal: &[Real], radius: Real) -> Vec<usize> {
    let n = mesh.vertex_count().min(signal.len());
    // 1-ring maxima: no neighbour is larger (ties broken by index)
    let mut is_max: Vec<bool> = (0..n).map(|i| signal[i].is_finite()).collect();
    let beats = |a: usize, b: usize| signal[a] > signal[b] || (signal[a] == signal[b] && a < b);
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if a >= n || b >= n {
                continue;
            }
            if beats(a, b) {
                is_max[b] = false;
            } else {
                is_max[a] = false;
            }
        }
    }
    let p = &mesh.positions;
    (0..n)
        .filter(|&i| is_max[i])
        .filter(|&i| (0..n).all(|j| j == i || !signal[j].is_finite() || (p[j] - p[i]).length() > radius || beats(i, j)))
        .collect()
}

/// The index of the vertex of `positions` nearest to `q` (brute force; `positions` non-empty).
pub(crate) fn nearest_vertex(positions: &[Vec3], q: Vec3) -> usize {
    let mut best = (0, Real::MAX);
    for (i, p) in positions.iter().enumerate() {
        let d = (*p - q).length_squared();
        if d < best.1 {
            best = (i, d);
        }
    }
    best.0
}

/// For every extremity of `from`, the extremity of `onto` nearest to its image (the vertex of `onto` whose
/// registered sphere position is nearest to the extremity's) and that distance, Euclidean on `onto`, in
/// units of sqrt(area of `onto`). `from_sphere`, `onto_sphere`: registered sphere positions (#V of each mesh).
/// `None` entries when `onto_extremities` or `onto_sphere` is empty.
pub(crate) fn nearest_extremities(
    from_sphere: &[Vec3],
    from_extremities: &[usize],
    onto: &TriMesh,
    onto_sphere: &[Vec3],
    onto_extremities: &[usize],
) -> Vec<Option<(usize, Real)>> {
    let scale = onto.area().sqrt();
    from_extremities
        .iter()
        .map(|&e| {
            if onto_sphere.is_empty() {
                return None;
            }
            let image = onto.positions[nearest_vertex(onto_sphere, from_sphere[e])];
            onto_extremities.iter().map(|&o| (o, (onto.positions[o] - image).length() / scale)).min_by(|a, b| a.1.total_cmp(&b.1))
        })
        .collect()
}

/// Mean over `from_extremities` of the distance from its image to the nearest of `onto_extremities`
/// ([`nearest_extremities`]), units of sqrt(area of `onto`). `NaN` when either extremity set is empty.
fn one_sided(from_sphere: &[Vec3], from_extremities: &[usize], onto: &TriMesh, onto_sphere: &[Vec3], onto_extremities: &[usize]) -> Real {
    if from_extremities.is_empty() || onto_extremities.is_empty() || onto_sphere.is_empty() {
        return Real::NAN;
    }
    let nearest = nearest_extremities(from_sphere, from_extremities, onto, onto_sphere, onto_extremities);
    nearest.iter().map(|n| n.map_or(Real::NAN, |(_, d)| d)).sum::<Real>() / from_extremities.len() as Real
}

/// Symmetric extremity mismatch of a registration: the mean of the source-to-target and target-to-source
/// one-sided distances from mapped extremities to the nearest extremity of the other shape (each in units of
/// sqrt(area) of the shape it is measured on). 0 when every extremity lands on one; smaller is better. `NaN`
/// when a shape has no extremity.
///
/// - `source`, `target`: the meshes; `source_sphere`, `target_sphere`: their registered sphere positions
///   (#V_s, #V_t unit vectors, in the common frame of the registration);
/// - `source_extremities`, `target_extremities`: from [`signal_extremities`].
pub fn extremity_mismatch(
    source: &TriMesh,
    source_sphere: &[Vec3],
    source_extremities: &[usize],
    target: &TriMesh,
    target_sphere: &[Vec3],
    target_extremities: &[usize],
) -> Real {
    0.5 * (one_sided(source_sphere, source_extremities, target, target_sphere, target_extremities)
        + one_sided(target_sphere, target_extremities, source, source_sphere, source_extremities))
}

/// Number of farthest-point samples of the geodesic distortion score (64).
pub const DISTORTION_SAMPLES: usize = 64;

/// `count` farthest-point samples of `mesh` (Euclidean distance, seeded at vertex 0; deterministic), at most
/// #V, in the order picked.
pub fn farthest_point_samples(mesh: &TriMesh, count: usize) -> Vec<usize> {
    let p = &mesh.positions;
    if p.is_empty() || count == 0 {
        return Vec::new();
    }
    let mut d = vec![Real::INFINITY; p.len()];
    let mut out = vec![0usize];
    while out.len() < count.min(p.len()) {
        let last = p[*out.last().expect("non-empty")];
        for (i, q) in p.iter().enumerate() {
            d[i] = d[i].min((*q - last).length());
        }
        let next = (0..p.len()).max_by(|&a, &b| d[a].total_cmp(&d[b])).expect("non-empty");
        out.push(next);
    }
    out
}

/// Geodesic distances between every two of `points` (vertex indices) on the mesh of `solver`, in units of
/// `scale` (pass sqrt(area) for dimensionless distances): `points.len()` rows of `points.len()` values.
///
/// # Errors
/// As [`HeatGeodesics::for_each_field`] (an index out of range).
pub fn pairwise_distances(solver: &HeatGeodesics, points: &[usize], scale: Real) -> Result<Vec<Vec<Real>>> {
    let mut rows = Vec::with_capacity(points.len());
    solver.for_each_field(points, &crate::Progress::none(), |_, field| rows.push(points.iter().map(|&j| field[j] / scale).collect()))?;
    Ok(rows)
}

/// Geodesic distortion of a registration: the mean over ordered pairs of `samples` (source vertices) of
/// `|d_S(a, b) - d_T(f(a), f(b))|`, both in units of sqrt(area) of their mesh, `f` = the target vertex whose
/// registered sphere position is nearest. 0 for an isometry carried exactly; smaller is better.
///
/// - `source_distances`: [`pairwise_distances`] of `samples` on the source, units of sqrt(source area);
/// - `source_sphere`, `target_sphere`: registered sphere positions (#V_s, #V_t unit vectors);
/// - `target`: heat-method solver of the target mesh, `target_scale` = sqrt(target area).
///
/// # Errors
/// As [`pairwise_distances`].
pub fn geodesic_distortion(
    source_distances: &[Vec<Real>],
    samples: &[usize],
    source_sphere: &[Vec3],
    target: &HeatGeodesics,
    target_sphere: &[Vec3],
    target_scale: Real,
) -> Result<Real> {
    let images: Vec<usize> = samples.iter().map(|&s| nearest_vertex(target_sphere, source_sphere[s])).collect();
    distortion_of_images(source_distances, &images, target, target_scale)
}

/// [`geodesic_distortion`] of a vertex map: `f = map` (#V_s target vertex indices).
///
/// # Errors
/// [`crate::Error::InvalidOption`] when a sample is beyond `map`; as [`pairwise_distances`] (a map entry out
/// of range).
pub fn vertex_map_distortion(source_distances: &[Vec<Real>], samples: &[usize], map: &[usize], target: &HeatGeodesics, target_scale: Real) -> Result<Real> {
    let images: Option<Vec<usize>> = samples.iter().map(|&s| map.get(s).copied()).collect();
    let images = images.ok_or_else(|| crate::Error::InvalidOption {
        name: "map",
        message: format!("a sample vertex beyond the map's {} entries", map.len()),
    })?;
    distortion_of_images(source_distances, &images, target, target_scale)
}

/// Everything the geodesic distortion of a pair's maps needs once per pair: [`DISTORTION_SAMPLES`]
/// farthest-point samples of the source, their pairwise geodesic distances (heat method), and the target's
/// heat-method solver.
pub struct DistortionProbe {
    samples: Vec<usize>,
    source_distances: Vec<Vec<Real>>,
    target: HeatGeodesics,
    target_scale: Real,
}

impl DistortionProbe {
    /// Prepares the probe of `source` -> `target` (two heat-method factorisations and
    /// [`DISTORTION_SAMPLES`] solves on the source).
    ///
    /// # Errors
    /// As [`HeatGeodesics::new`].
    pub fn new(source: &TriMesh, target: &TriMesh) -> Result<Self> {
        let heat = crate::eval::HeatOptions::default();
        let source_heat = HeatGeodesics::new(source, &heat)?;
        let samples = farthest_point_samples(source, DISTORTION_SAMPLES);
        let source_distances = pairwise_distances(&source_heat, &samples, source.area().sqrt())?;
        Ok(Self { samples, source_distances, target: HeatGeodesics::new(target, &heat)?, target_scale: target.area().sqrt() })
    }

    /// [`geodesic_distortion`] of registered spheres (#V_s, #V_t unit vectors).
    ///
    /// # Errors
    /// As [`pairwise_distances`].
    pub fn of_spheres(&self, source_sphere: &[Vec3], target_sphere: &[Vec3]) -> Result<Real> {
        geodesic_distortion(&self.source_distances, &self.samples, source_sphere, &self.target, target_sphere, self.target_scale)
    }

    /// [`vertex_map_distortion`] of a vertex map (#V_s target vertex indices).
    ///
    /// # Errors
    /// As [`pairwise_distances`] (an index out of range).
    pub fn of_vertex_map(&self, map: &[usize]) -> Result<Real> {
        vertex_map_distortion(&self.source_distances, &self.samples, map, &self.target, self.target_scale)
    }
}

/// Pearson correlation, over the source vertices `i`, of `source_signal[i]` and `target_signal[map[i]]`: how
/// well a vertex map (#V_s target vertex indices) carries a per-vertex signal onto the other shape's, in
/// `[-1, 1]` (1 = an affine image). `NaN` when either side is constant or the map is empty.
///
/// Used with the smoothed signed mean curvature ([`crate::operators::smoothed_mean_curvature`]) of both
/// shapes to choose between rotation candidates (docs/registration.md section 14): a front-to-back half turn
/// of a body is nearly an isometry, so distances and heat kernel signatures barely tell it from the right
/// rotation, but it carries the convex front onto the back, the toes onto the heels, the kneecaps onto the
/// hollows of the knees.
///
/// # Panics
/// If an entry of `map` is out of range of `target_signal`, or `map` is longer than `source_signal`.
pub fn signal_correlation(source_signal: &[Real], target_signal: &[Real], map: &[usize]) -> Real {
    let n = map.len() as Real;
    let pairs = || map.iter().enumerate().map(|(i, &j)| (source_signal[i], target_signal[j]));
    let (ma, mb) = pairs().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (ma, mb) = (ma / n, mb / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in pairs() {
        let (x, y) = (x - ma, y - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    if saa > 0.0 && sbb > 0.0 {
        sab / (saa * sbb).sqrt()
    } else {
        Real::NAN
    }
}

/// [`signal_correlation`] through the nearest-vertex map of the rigidly rotated source sphere onto the target
/// sphere, before any registration: source vertex `i` maps to the target vertex nearest to
/// `rotation * source_sphere[i]` (`target_sphere` locates on the target's sphere map; `source_sphere` is the
/// source's, #Vs unit vectors). In `[-1, 1]`, `NaN` when either signal is constant over the pairs. Cost: one
/// nearest-vertex query per source vertex.
///
/// The pipeline uses it as a cheap gate for half-turn candidates ([`crate::pipeline::MatchOptions::half_turn_margin`]).
pub fn rigid_signal_correlation(
    source_sphere: &[Vec3],
    rotation: crate::math::Mat3,
    target_sphere: &MeshLocator,
    source_signal: &[Real],
    target_signal: &[Real],
) -> Real {
    let map: Vec<usize> = source_sphere.iter().map(|p| target_sphere.nearest_vertex((rotation * *p).normalize())).collect();
    signal_correlation(source_signal, target_signal, &map)
}

/// Mean over ordered pairs `i != j` of `|source_distances[i][j] - d_T(images[i], images[j]) / target_scale|`
/// (`NaN` for fewer than two samples).
fn distortion_of_images(source_distances: &[Vec<Real>], images: &[usize], target: &HeatGeodesics, target_scale: Real) -> Result<Real> {
    let dt = pairwise_distances(target, images, target_scale)?;
    let (mut sum, mut count) = (0.0, 0usize);
    for i in 0..images.len() {
        for j in 0..images.len() {
            if i != j {
                sum += (source_distances[i][j] - dt[i][j]).abs();
                count += 1;
            }
        }
    }
    Ok(if count > 0 { sum / count as Real } else { Real::NAN })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::icosphere;

    #[test]
    fn extremities_are_the_isolated_maxima() {
        let mesh = icosphere(3);
        // two bumps: at +z (height 1) and at +x (height 0.5); radius 0.5 separates them
        let signal: Vec<f64> = mesh
            .positions
            .iter()
            .map(|p| (-(*p - Vec3::Z).length_squared() * 8.0).exp() + 0.5 * (-(*p - Vec3::X).length_squared() * 8.0).exp())
            .collect();
        let ext = signal_extremities(&mesh, &signal, 0.5);
        assert_eq!(ext.len(), 2, "{ext:?}");
        let tops: Vec<Vec3> = ext.iter().map(|&i| mesh.positions[i]).collect();
        assert!(tops.iter().any(|p| (*p - Vec3::Z).length() < 0.1) && tops.iter().any(|p| (*p - Vec3::X).length() < 0.1));
        // a radius reaching from one bump to the other keeps only the higher one
        let ext = signal_extremities(&mesh, &signal, 2.5);
        assert_eq!(ext.len(), 1);
        assert!((mesh.positions[ext[0]] - Vec3::Z).length() < 0.1);
        // non-finite values are never extremities
        assert!(signal_extremities(&mesh, &vec![f64::NAN; mesh.vertex_count()], 0.3).is_empty());
    }

    #[test]
    fn distortion_is_zero_for_the_identity_and_grows_with_a_wrong_turn() {
        // an ellipsoid: a quarter turn about its long axis is no isometry
        let mut mesh = icosphere(3);
        mesh.positions.iter_mut().for_each(|p| *p = Vec3::new(p.x * 2.0, p.y, p.z * 0.5));
        let sphere: Vec<Vec3> = mesh.positions.iter().map(|p| p.normalize()).collect();
        let heat = HeatGeodesics::new(&mesh, &crate::eval::HeatOptions::default()).unwrap();
        let samples = farthest_point_samples(&mesh, 16);
        assert_eq!(samples.len(), 16);
        assert!(samples.iter().collect::<std::collections::HashSet<_>>().len() == 16);
        let scale = mesh.area().sqrt();
        let d = pairwise_distances(&heat, &samples, scale).unwrap();
        assert!(d.iter().enumerate().all(|(i, row)| row.len() == 16 && row[i].abs() < 1e-9));
        assert!(geodesic_distortion(&d, &samples, &sphere, &heat, &sphere, scale).unwrap() < 1e-12);
        let turned: Vec<Vec3> = sphere.iter().map(|p| Vec3::new(p.x, -p.z, p.y)).collect();
        let wrong = geodesic_distortion(&d, &samples, &turned, &heat, &sphere, scale).unwrap();
        assert!(wrong > 0.02, "{wrong}");
        assert!(farthest_point_samples(&mesh, 0).is_empty());
    }

    #[test]
    fn mismatch_is_zero_for_the_identity_and_grows_with_a_wrong_turn() {
        let mesh = icosphere(3);
        let signal: Vec<f64> = mesh.positions.iter().map(|p| (-(*p - Vec3::Z).length_squared() * 8.0).exp() + 0.8 * (-(*p - Vec3::X).length_squared() * 8.0).exp()).collect();
        let ext = signal_extremities(&mesh, &signal, 0.5);
        assert_eq!(ext.len(), 2);
        let sphere: Vec<Vec3> = mesh.positions.iter().map(|p| p.normalize()).collect();
        assert!(extremity_mismatch(&mesh, &sphere, &ext, &mesh, &sphere, &ext) < 1e-12);
        // a half turn about y takes +z to -z and +x to -x: both extremities land far from any extremity
        let turned: Vec<Vec3> = sphere.iter().map(|p| Vec3::new(-p.x, p.y, -p.z)).collect();
        let wrong = extremity_mismatch(&mesh, &turned, &ext, &mesh, &sphere, &ext);
        assert!(wrong > 0.2, "{wrong}");
        assert!(extremity_mismatch(&mesh, &sphere, &[], &mesh, &sphere, &ext).is_nan());
    }

    #[test]
    fn rigid_correlation_is_one_for_the_identity_and_negative_for_a_half_turn() {
        let mesh = icosphere(3);
        let sphere: Vec<Vec3> = mesh.positions.iter().map(|p| p.normalize()).collect();
        let locator = MeshLocator::new(&sphere, &mesh.faces);
        let signal: Vec<f64> = sphere.iter().map(|p| p.z + 0.5 * p.x).collect();
        let same = rigid_signal_correlation(&sphere, crate::math::Mat3::IDENTITY, &locator, &signal, &signal);
        assert!((same - 1.0).abs() < 1e-12, "{same}");
        // the half turn about y carries z onto -z and x onto -x
        let turn = crate::align::half_turn(Vec3::Y);
        let turned = rigid_signal_correlation(&sphere, turn, &locator, &signal, &signal);
        assert!(turned < -0.99, "{turned}");
        // a quarter turn about z keeps the z part only: correlation 1 / (1 + 0.25) = 0.8
        let quarter = crate::math::Mat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let part = rigid_signal_correlation(&sphere, quarter, &locator, &signal, &signal);
        assert!((part - 0.8).abs() < 0.05, "{part}");
        assert!(rigid_signal_correlation(&sphere, turn, &locator, &vec![1.0; sphere.len()], &signal).is_nan());
    }
}
