//! Spectral refinement of a vertex-to-vertex map by ZoomOut (Melzi, Ren, Rodolà, Sharma, Wonka,
//! Ovsjanikov, "ZoomOut: Spectral Upsampling for Efficient Shape Correspondence", SIGGRAPH Asia 2019).
//!
//! Given a map `T` from source vertices to target vertices and the Laplace-Beltrami eigenbases `Phi_S`
//! (`n_S x K`) and `Phi_T` (`n_T x K`), each `M`-orthonormal on its unit-area shape, one round at basis size
//! `k`:
//! 1. the functional map `C = Phi_S[:, :k]^T M_S Pi_T Phi_T[:, :k]` (`k x k`), where `Pi_T` is the 0/1
//!    matrix of `T`: the least-squares transfer of target functions to the source (updated from the
//!    previous round's where the map changed, [`super::functional_map`]);
//! 2. the new map: every source vertex `i` goes to the target vertex whose spectral coordinates
//!    `Phi_T[j, :k]` are nearest to `Phi_S[i, :k] C` (exact nearest neighbour, [`super::kd_tree`]; from
//!    [`ZoomOutOptions::descent_from`] on, a descent on the target mesh from the previous round's vertex).
//!
//! `k` grows from [`ZoomOutOptions::k_start`] to [`ZoomOutOptions::k_end`] by
//! [`ZoomOutOptions::step`]. Starting small keeps the map smooth while the basis grows; at the end the
//! map is as detailed as `k_end` eigenfunctions can resolve. The result is a vertex map
//! ([`vertex_points`] makes it surface points). Interpolating within the triangles around the chosen vertex
//! (the point whose interpolated coordinates are nearest) was measured worse than the vertex itself (horse0
//! -> horse15: mean NGE 0.0222 vs 0.0199; built-in sample pair 0.0068 vs 0.0049) and is not offered.
//!
//! With anchors (positions of both shapes in one frame, [`Anchors`]; for the pipeline the registered
//! spheres) each search also weighs how far the candidate is from where the anchors put the vertex. After
//! this first pass, [`ZoomOutOptions::reanchor_passes`] more passes run the rounds again, each anchored on
//! the previous pass's maps, smoothed over the mesh ([`ZoomOutOptions::reanchor_smoothing`]): the anchors
//! then stop pulling the map back towards the registration's errors.
//!
//! The method assumes the shapes are close to isometric (their eigenfunctions then correspond through a
//! nearly orthogonal `C`); it keeps the global choice of the input map (a map onto the mirror image stays
//! one) and improves its local accuracy.

use crate::error::Result;
use crate::nearest_point::SurfacePoint;
use crate::operators::eigen::EigenPairs;
use crate::operators::{mass_matrix, MassKind};
use crate::progress::Progress;
use crate::TriMesh;

use super::functional_map::RoundFunctionalMap;
use super::kd_tree::KdTree;
use super::squared_distance::squared_distance;
use crate::parallel::both;
use crate::operators::dense::dense_product;
use faer::{Accum, MatMut, MatRef};

/// Most re-anchored passes [`ZoomOutOptions::check`] accepts.
pub const MAX_REANCHOR_PASSES: usize = 50;

/// Most rounds of [`ZoomOutOptions::reanchor_smoothing`] [`ZoomOutOptions::check`] accepts.
pub const MAX_REANCHOR_SMOOTHING: usize = 100;

/// Largest [`ZoomOutOptions::reanchor_extrapolation`] [`ZoomOutOptions::check`] accepts, a bound against
/// runaway values: on Sumner pairs 2 already makes accurate maps drift (docs/registration.md section 23).
pub const MAX_REANCHOR_EXTRAPOLATION: f64 = 10.0;

/// Parameters of [`zoomout`]. Basis sizes count eigenfunctions, the constant one included.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZoomOutOptions {
    /// Basis size of the first round. Default 20.
    pub k_start: usize,
    /// Basis size of the last round (clamped to the eigenpairs available). Default 200 (docs/registration.md
    /// section 17: on Sumner cat-01 -> cat-05 mean NGE 0.0331 at 100, 0.0262 at 200, 0.0239 at 300; the
    /// pipeline solves for these eigenpairs with the HKS's, the eigensolve about 3x as long as for 100: 0.7-0.9
    /// s instead of 0.25 s per shape of 7 207 vertices).
    pub k_end: usize,
    /// Growth of the basis per round (>= 1). Default 20: 10 rounds from 20 to 200 (docs/registration.md
    /// section 19: with the re-anchored passes after it, the first pass by 20 ends where one by 10 does, at
    /// about half the time).
    pub step: usize,
    /// Weight `w` of the anchor term (see [`Anchors`]): the search minimises
    /// `|Phi_S[i] C - Phi_T[j]|^2 + w^2 |a_S[i] - a_T[j]|^2`, with `Phi` the eigenfunctions of the unit-area
    /// shapes (`M`-orthonormal, so of order 1) and `a` the anchor positions (for the pipeline: the
    /// registered spheres, unit radius; chord lengths). 0 = plain ZoomOut. Default 5. Measured (mean NGE,
    /// docs/registration.md sections 9 and 10): without anchors parts of a leg of the built-in sample pair
    /// went to the mirror leg (p99 0.043 -> 0.16). With the maps refined apart, 20 was best for Sumner (first
    /// 10 + 10 pairs, weight 10 / 20 / 40: cat 0.0292 / 0.0261 / 0.0257, lion 0.0244 / 0.0229 / 0.0233). With
    /// the maps refined together ([`ZoomOutOptions::bidirectional`]), weight 20 / 10 / 5: Sumner 20 pairs
    /// 0.0212 / 0.0209 / 0.0212 (border 0.0270 / 0.0256 / 0.0249), TOSCA 29 pairs (4 per class, no wrong
    /// global match) 0.0180 / 0.0160 / 0.0150, sample pair 0.0056 / 0.0043 / 0.0030.
    /// Weaker anchors cost search time (far candidates are rejected later): both maps of Sumner cat-01 ->
    /// cat-05 refine in 0.45 s at 20, 1.17 s at 5. (All measured in 20 ... 100 eigenfunctions with exact
    /// searches, the defaults before section 17.)
    pub anchor_weight: f64,
    /// For a pair of maps ([`zoomout_pair`]): refine both directions with one functional map per round,
    /// the consensus `C = (C_ST + C_TS^T) / 2` of the forward map's `C_ST` and the backward map's `C_TS`
    /// (for near-isometric unit-area shapes `C_TS` is close to the inverse, hence the transpose, of
    /// `C_ST`). Where one map is many-to-one, the other still covers the region, so each corrects the
    /// other. `false` refines the two maps independently (as two [`zoomout()`] calls). Default `true`.
    /// Measured in docs/registration.md section 10.
    pub bidirectional: bool,
    /// From this basis size on, each search is a descent on the mesh instead of the exact k-d tree search:
    /// from the vertex the previous round chose, to the nearest of it and its neighbours (the vertices that
    /// share an edge with it), until the current vertex is nearer than all its neighbours. Past the first
    /// rounds the map moves by a few edges per round, so the descent finds what the exact search finds at a
    /// small part of its cost, which grows with the dimension `k + 3`. `usize::MAX` = always exact. Default
    /// 60 (docs/registration.md sections 17 and 19: under the first pass by 20, the descent from 40 stopped in
    /// a wrong valley on TOSCA michael18 -> michael5, p99 0.38 against 0.054 from 60).
    pub descent_from: usize,
    /// Passes after the first, each anchored on the previous pass's maps instead of the given anchors
    /// (only with anchors and `anchor_weight > 0`). Pass `p >= 1` starts from the previous pass's maps and
    /// runs the rounds `k_start, k_start + reanchor_step, ... k_end` again, every search a descent, with
    /// weight [`ZoomOutOptions::reanchor_weight`] ([`ZoomOutOptions::reanchor_last_weight`] in the last), and anchors that move with the maps: source vertex `i`
    /// is anchored at the target anchor of the vertex the previous pass sent it to, `a_T[T(i)]`, and looks
    /// among the target anchors `a_T`; in [`zoomout_pair`] target vertex `j` is anchored at `a_S[B(j)]` and
    /// looks among `a_S` (both smoothed over the mesh, [`ZoomOutOptions::reanchor_smoothing`]). The given anchors (for the pipeline: the registered spheres) hold the first pass
    /// to the registration; the later passes hold each pass to the previous one, so the low rounds start
    /// again from a map better than the registration. 0 = one pass (the refinement of the tenth and eleventh
    /// sessions). Default 6 (docs/registration.md sections 19-21 and docs/bench.md: with 4 passes Sumner
    /// cat-01 -> cat-05 mean NGE 0.0265 -> 0.0209, lion-01 -> lion-05 0.0150 -> 0.0119, all 144 Sumner pairs
    /// (cube) 0.0215 -> 0.0174; with the smoothed anchors and firmer last pass of section 21, 4 -> 6 passes:
    /// cat-01 -> cat-05 0.0197 -> 0.0184, lion-01 -> lion-05 0.0107 -> 0.0099, all 144 Sumner pairs
    /// (cube) cat 0.0173 -> 0.0170 and lion 0.0156 -> 0.0144 (22 pairs better by more than 0.002, none worse;
    /// p99 over 0.15 on 3 cat and 3 lion pairs, 4 and 3 before), all 273 TOSCA test pairs 0.0227 -> 0.0224
    /// (7 better, none worse); end to end on cat-01 -> cat-05 4.12 -> 4.46 s, medians of 3 alternating runs, docs/registration.md
    /// section 22). Measured
    /// with the maps refined together
    /// ([`ZoomOutOptions::bidirectional`]); refined apart, the passes raised the built-in sample pair's p99
    /// (0.030 -> 0.048, `cubecorr match` + `eval`).
    pub reanchor_passes: usize,
    /// Growth of the basis per round in the re-anchored passes (>= 1). Default 20.
    pub reanchor_step: usize,
    /// Rounds of smoothing of the moved anchors of every re-anchored pass ([`ZoomOutOptions::reanchor_passes`];
    /// at most [`MAX_REANCHOR_SMOOTHING`]). In each round every vertex's moved anchor becomes the mean of its
    /// own and its mesh neighbours' (the vertices that share an edge with it; uniform weights), then is
    /// scaled back to its own length before the round (anchors on a sphere about the origin, as the
    /// pipeline's registered spheres, stay on it). A vertex the previous pass sent a little astray is then
    /// anchored where its neighbourhood went. 0 = the moved anchors as they are (the twelfth and thirteenth
    /// sessions). Default 3 (docs/registration.md section 21: all 144 Sumner pairs (cube) cat 0.0180 ->
    /// 0.0177, lion 0.0168 -> 0.0161, none worse by more than 0.002; cat-01 -> cat-05 mean NGE 0.0209 ->
    /// 0.0202, lion-01 -> lion-05 0.0119 -> 0.0107, p95 0.0509 -> 0.0465; TOSCA 0.0234 -> 0.0229; 1 and 5
    /// rounds about as good, 10 no better; the cost is a few milliseconds).
    pub reanchor_smoothing: usize,
    /// Anchor weight of the re-anchored passes (finite, >= 0; see [`ZoomOutOptions::anchor_weight`]).
    /// Default 5, the first pass's weight (docs/registration.md section 19: at 2.5 the passes move further
    /// on the pairs whose registration is far off, but pairs that were already accurate drift away, e.g.
    /// Sumner cat-06 -> cat-05 0.0062 -> 0.0079 against 0.0068 at 5).
    pub reanchor_weight: f64,
    /// Anchor weight of the last re-anchored pass (finite, >= 0; see [`ZoomOutOptions::anchor_weight`]).
    /// Default 10, twice [`ZoomOutOptions::reanchor_weight`]: the earlier passes move the map away from the
    /// registration's errors; the last one, held more firmly to the previous pass's smoothed maps, settles
    /// it (docs/registration.md section 21: Sumner cat-06 -> cat-05 mean NGE 0.0066 -> 0.0062, lion-07 ->
    /// lion-08 0.0123 -> 0.0109, cat-01 -> cat-05 0.0202 -> 0.0197; the pairs whose registration is far off
    /// about 0.0002 worse).
    pub reanchor_last_weight: f64,
    /// Over-relaxation `beta` of the moved anchors (finite, `0 <= beta <=` [`MAX_REANCHOR_EXTRAPOLATION`]).
    /// Every re-anchored pass but the last is anchored not at the previous pass's smoothed maps `m` but
    /// beyond them, at `m + beta (m - p)` scaled back to the length of `m`, with `p` the anchors the previous
    /// pass was held to (the given anchors for the first re-anchored pass). Each pass moves the maps only
    /// part of the way from its anchors towards where the spectral term pulls them; going on in the same
    /// direction lets fewer passes walk further away from the registration's errors. The last pass
    /// ([`ZoomOutOptions::reanchor_last_weight`]) is anchored at `m` itself, so it settles the maps without
    /// the extrapolation. 0 = the anchors at `m` in every pass (the fifteenth session's refinement). Default
    /// 1 (docs/registration.md section 23: Sumner cat-01 -> cat-05 mean NGE 0.0184 -> 0.0147, p95 0.0552
    /// -> 0.0498; all 144 Sumner pairs (cube) cat 0.0170 -> 0.0170, lion 0.0144 -> 0.0135, 15 pairs better
    /// by more than 0.002, 2 worse, accurate cat pairs drifting by about 0.001-0.003; at 1.5 and 2 accurate
    /// pairs drift more, cat-06 -> cat-05 0.0063 -> 0.0080 / 0.0082).
    pub reanchor_extrapolation: f64,
    /// For a pair of maps refined together ([`zoomout_pair`] with [`ZoomOutOptions::bidirectional`]): search
    /// by both directions' spectral residuals. Source vertex
    /// `i` goes to the target vertex `j` that minimises the mean of `|Phi_S[i] C_ST - Phi_T[j]|^2` (the
    /// forward residual, the only one of plain ZoomOut) and `|Phi_S[i] - Phi_T[j] C_TS|^2` (how far `i` is
    /// from where the backward map's functional map sends `j`), plus the anchor term; target vertices
    /// likewise with the roles swapped. Both embeddings are made every round anyway, so the cost is the
    /// searches' longer distances. A candidate that the forward embedding alone finds near but whose own
    /// coordinates the backward map would send elsewhere is passed over, so the maps are pulled towards
    /// being each other's inverse (the bijectivity term of Ren, Melzi, Wonka, Ovsjanikov, "Discrete
    /// Optimization for Shape Matching", SGP 2021). `false`: the forward residual alone (the twenty-eighth
    /// session's refinement). Maps refined apart, and [`zoomout()`] (one map), have no backward embedding to
    /// search by and ignore it. Default `true` (docs/registration.md section 35).
    pub symmetric_search: bool,
    /// Weight `w_d` of the descriptor term of [`zoomout_pair`]'s searches (finite, >= 0; only where
    /// [`Descriptors`] are given): the search adds `w_d^2 |d_S[i] - d_T[j]|^2` to the spectral residual and
    /// the anchor term (`2 w_d^2 |...|^2` with [`ZoomOutOptions::symmetric_search`], as the anchors' weight
    /// grows by `sqrt 2` there), in every round and pass. The pipeline's descriptor's first column is the
    /// smoothed signed mean curvature of both shapes, standardised over both together (`crate::pipeline`'s
    /// `refinement_descriptors`), so `w_d` weighs one standard deviation of it against the spectral
    /// residual (eigenfunctions of order 1) and the anchor chord times [`ZoomOutOptions::anchor_weight`].
    /// The spectral coordinates and the anchors barely tell a slid map from the truth where the
    /// registration has moved a whole region (Sumner lion-04 -> lion-06: mean NGE 0.048, HKS agreement
    /// 0.967 against 0.984 at the ground truth), while the curvature does (agreement 0.689 against 0.974).
    /// 0 = none (the refinement up to the thirty-fifth session). Default **2** (docs/registration.md
    /// section 43).
    pub descriptor_weight: f64,
    /// Largest squared descriptor difference that a descent's search counts (units of the descriptors
    /// squared, > 0; for the pipeline's standardised curvature 1 = one standard deviation squared): the
    /// descents (the rounds from [`ZoomOutOptions::descent_from`] on, and every re-anchored pass) add
    /// `w_d^2 min(|d_S[i] - d_T[j]|^2, cap)`, so where the pose has changed the curvature the descents are
    /// not dragged, round after round and pass after pass, towards vertices of like curvature further away,
    /// while near candidates are still told apart by it. The exact searches (the first pass's rounds under
    /// `descent_from`) count the whole square: their k-d tree holds the descriptor as coordinates. `None` =
    /// no cap anywhere. Default
    /// **`Some(1.0)`** (docs/registration.md section 43: without it Sumner cat-06 -> cat-04 mean NGE 0.0180
    /// -> 0.0459, p99 0.072 -> 0.244, 1170 vertices of one side of the body's front slid by about 0.05
    /// sqrt(area); with it 0.0155 / 0.071).
    pub descriptor_cap: Option<f64>,
    /// How many passes, in order (the first, then the re-anchored ones), count the descriptor columns past
    /// [`Descriptors::capped`] (for the pipeline: the HKS columns of `MatchOptions::hks_descriptor_weight`);
    /// the later passes count only the capped ones. The HKS tells a wrongly placed region from the right
    /// one where the registration left it far off (TOSCA cat1 -> cat9's head), but nudges the last
    /// passes' fine placement off where the pose has changed it (Sumner lion-04 -> lion-06). Default
    /// **2** (docs/registration.md section 45).
    pub descriptor_extra_passes: usize,
}

impl Default for ZoomOutOptions {
    fn default() -> Self {
        Self {
            k_start: 20,
            k_end: 200,
            step: 20,
            anchor_weight: 5.0,
            bidirectional: true,
            descent_from: 60,
            reanchor_passes: 6,
            reanchor_step: 20,
            reanchor_smoothing: 3,
            reanchor_weight: 5.0,
            reanchor_last_weight: 10.0,
            reanchor_extrapolation: 1.0,
            symmetric_search: true,
            descriptor_weight: 2.0,
            descriptor_cap: Some(1.0),
            descriptor_extra_passes: 2,
        }
    }
}

impl ZoomOutOptions {
    /// Checks the values: `1 <= k_start <= k_end`, `step >= 1`, `reanchor_step >= 1`, every weight finite and
    /// `>= 0`, at most [`MAX_REANCHOR_PASSES`] re-anchored passes and [`MAX_REANCHOR_SMOOTHING`] rounds of
    /// smoothing, the extrapolation in `0 ..= MAX_REANCHOR_EXTRAPOLATION`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidOption`] named `zoomout`, saying which rule failed.
    pub fn check(&self) -> Result<()> {
        let bad = |message: String| Err(crate::Error::InvalidOption { name: "zoomout", message });
        if self.step == 0 || self.k_start == 0 || self.k_start > self.k_end {
            return bad(format!("need 1 <= k_start <= k_end and step >= 1, got {self:?}"));
        }
        if !(self.anchor_weight.is_finite() && self.anchor_weight >= 0.0) {
            return bad(format!("anchor_weight must be finite and >= 0, got {}", self.anchor_weight));
        }
        if self.reanchor_step == 0 {
            return bad("reanchor_step must be >= 1".into());
        }
        if !(self.reanchor_weight.is_finite() && self.reanchor_weight >= 0.0) {
            return bad(format!("reanchor_weight must be finite and >= 0, got {}", self.reanchor_weight));
        }
        if !(self.reanchor_last_weight.is_finite() && self.reanchor_last_weight >= 0.0) {
            return bad(format!("reanchor_last_weight must be finite and >= 0, got {}", self.reanchor_last_weight));
        }
        if self.reanchor_passes > MAX_REANCHOR_PASSES {
            return bad(format!("reanchor_passes must be at most {MAX_REANCHOR_PASSES}, got {}", self.reanchor_passes));
        }
        if self.reanchor_smoothing > MAX_REANCHOR_SMOOTHING {
            return bad(format!("reanchor_smoothing must be at most {MAX_REANCHOR_SMOOTHING}, got {}", self.reanchor_smoothing));
        }
        if !(self.descriptor_weight.is_finite() && self.descriptor_weight >= 0.0) {
            return bad(format!("descriptor_weight must be finite and >= 0, got {}", self.descriptor_weight));
        }
        if let Some(cap) = self.descriptor_cap.filter(|c| !(*c > 0.0)) {
            return bad(format!("descriptor_cap must be > 0 (or null: no cap), got {cap}"));
        }
        if !(0.0..=MAX_REANCHOR_EXTRAPOLATION).contains(&self.reanchor_extrapolation) {
            return bad(format!(
                "reanchor_extrapolation must be in 0 ..= {MAX_REANCHOR_EXTRAPOLATION}, got {}",
                self.reanchor_extrapolation
            ));
        }
        Ok(())
    }
}

/// Per-vertex descriptors that both shapes should agree on at corresponding vertices, for the descriptor
/// term of [`zoomout_pair`] ([`ZoomOutOptions::descriptor_weight`]): row-major `#V_S x dims` and
/// `#V_T x dims`, in units the caller has made comparable (for the pipeline: the smoothed mean curvature,
/// standardised over both shapes, one column).
#[derive(Debug, Clone, Copy)]
pub struct Descriptors<'a> {
    /// Row-major `#V_S x dims`.
    pub source: &'a [f64],
    /// Row-major `#V_T x dims`.
    pub target: &'a [f64],
    /// Columns (>= 1).
    pub dims: usize,
    /// How many leading columns the descents' cap ([`ZoomOutOptions::descriptor_cap`]) bounds, together
    /// (`<= dims`): a descent counts `min(sum of their squared differences, cap)` plus the whole squared
    /// difference of every later column (for the pipeline: 1, the curvature; the HKS columns of
    /// `MatchOptions::hks_descriptor_weight` are not capped).
    pub capped: usize,
}

/// Positions that tie the refined map to the input map's geometry: `source[i]` and `target[j]` in one
/// common 3-D frame (for the pipeline: the registered source and target spheres), so that a vertex is not
/// sent far from where the input map put it (for example onto the mirror-symmetric limb, where the
/// spectral coordinates alone can be nearly as close).
#[derive(Debug, Clone, Copy)]
pub struct Anchors<'a> {
    /// #V_S positions.
    pub source: &'a [crate::math::Vec3],
    /// #V_T positions.
    pub target: &'a [crate::math::Vec3],
}

/// A shape's spectral coordinates: the first `k` eigenfunctions at every vertex, and the same rows
/// multiplied by the mass matrix of the eigenproblem (for the `M`-inner products of the functional map).
#[derive(Debug, Clone, PartialEq)]
pub struct SpectralBasis {
    /// Vertices `n`.
    pub n: usize,
    /// Eigenfunctions `k`.
    pub k: usize,
    /// Row-major `n x k`: `rows[v * k + i] = phi_i(v)`.
    pub rows: Vec<f64>,
    /// Row-major `n x k`: `(M phi_i)(v)`.
    pub mass_rows: Vec<f64>,
    /// For each vertex, the vertices that share an edge with it ([`TriMesh::vertex_neighbours`]), for the
    /// descent search ([`ZoomOutOptions::descent_from`]).
    pub neighbours: Vec<Vec<usize>>,
}

impl SpectralBasis {
    /// The basis of `pairs` (eigenpairs of `unit_mesh`, `M`-orthonormal for the mass of kind `mass`, as
    /// [`crate::hks::HksSolver`] computes them on the unit-area copy of a mesh).
    ///
    /// # Panics
    /// If `pairs.n != unit_mesh.vertex_count()`.
    pub fn new(pairs: &EigenPairs, unit_mesh: &TriMesh, mass: MassKind) -> Self {
        let (n, k) = (pairs.n, pairs.len());
        assert_eq!(n, unit_mesh.vertex_count(), "eigenpairs and mesh differ in size");
        let m = mass_matrix(unit_mesh, mass);
        let mut rows = vec![0.0; n * k];
        let mut mass_rows = vec![0.0; n * k];
        for i in 0..k {
            let phi = pairs.vector(i);
            for v in 0..n {
                rows[v * k + i] = phi[v];
            }
        }
        // row r of M Phi: the sum over the columns c of M (in order) of M[r, c] times row c of Phi, added a
        // whole row at a time (each entry gets the same terms in the same order as column by column)
        for (col, column) in m.col_iter().enumerate() {
            let phi_row = &rows[col * k..(col + 1) * k];
            for (&r, &a) in column.row_indices().iter().zip(column.values()) {
                for (y, &x) in mass_rows[r * k..(r + 1) * k].iter_mut().zip(phi_row) {
                    *y += a * x;
                }
            }
        }
        Self { n, k, rows, mass_rows, neighbours: unit_mesh.vertex_neighbours() }
    }

    /// The first `k` spectral coordinates of vertex `v`.
    pub(super) fn row(&self, v: usize, k: usize) -> &[f64] {
        &self.rows[v * self.k..v * self.k + k]
    }
}

/// What [`zoomout`] returns: the refined vertex map and the last round's source embedding.
#[derive(Debug, Clone)]
pub struct ZoomOutMap {
    /// For each source vertex, its target vertex.
    pub vertices: Vec<usize>,
    /// Basis size of the last round.
    pub k: usize,
    /// Row-major `n_S x k`: `Phi_S[i, :k] C` of the last round, the spectral coordinates each source vertex
    /// looked for on the target.
    pub embedding: Vec<f64>,
    /// Fraction of source vertices whose target vertex changed, from the input map to the result.
    pub changed: f64,
}

/// Refines `map` (for each source vertex a target vertex) by ZoomOut with the given bases, tied to
/// `anchors` when given and `opts.anchor_weight > 0`.
///
/// Progress is reported as `(stage, round / rounds)`.
///
/// # Errors
/// [`crate::Error::InvalidOption`] when `map` or `anchors` have the wrong length, `map` an index out of
/// range, a basis is empty or `opts` is inconsistent (`step == 0`, `k_start == 0`, `k_start > k_end`, a
/// negative or non-finite `anchor_weight`); [`crate::Error::Cancelled`].
pub fn zoomout(
    source: &SpectralBasis,
    target: &SpectralBasis,
    map: &[usize],
    anchors: Option<Anchors>,
    opts: &ZoomOutOptions,
    progress: &Progress,
    stage: &str,
) -> Result<ZoomOutMap> {
    opts.check()?;
    check_map(map, source.n, target.n, "map")?;
    let anchors = active_anchors(anchors, source.n, target.n, opts)?;
    let passes = pass_plans(source, target, opts, anchors.is_some())?;
    let rounds: usize = passes.iter().map(|p| p.sizes.len()).sum();
    let mut current = map.to_vec();
    let mut embedding = Vec::new();
    let mut functional_map = None;
    let mut done = 0;
    // the source anchors of the previous pass (none: the given ones)
    let mut moved: Option<Vec<crate::math::Vec3>> = None;
    progress.report(stage, 0.0)?;
    for (index, pass) in passes.iter().enumerate() {
        // pass 0 looks from the given source anchors, later ones from where the previous pass sent each vertex
        if let Some(a) = anchors.filter(|_| index > 0) {
            let before = moved.as_deref().unwrap_or(a.source);
            moved = Some(moved_anchors(&current, a.target, before, &source.neighbours, opts, pass.extrapolate));
        }
        let looks = anchors.map(|a| (moved.as_deref().unwrap_or(a.source), a.target));
        for &k in &pass.sizes {
            // the previous round's embedding is not needed any more: freed before this round's buffers are made
            drop(std::mem::take(&mut embedding));
            let c = RoundFunctionalMap::next(functional_map.take(), source, target, &current, k);
            embedding = embed(source, c.matrix(), k);
            functional_map = Some(c);
            let search = RowSearch { onto: target, anchors: looks, w: pass.weight, embedding: &embedding, reverse: None, k, descriptors: None };
            search.run(k >= pass.descent_from, &mut current);
            done += 1;
            progress.report(stage, done as f64 / rounds as f64)?;
        }
    }
    let changed = changed_fraction(&current, map);
    let k = *passes.last().and_then(|p| p.sizes.last()).expect("at least one round");
    Ok(ZoomOutMap { vertices: current, k, embedding, changed })
}

/// One pass of the refinement: its basis sizes, anchor weight and the basis size from which it searches by
/// descent.
struct PassPlan {
    sizes: Vec<usize>,
    weight: f64,
    descent_from: usize,
    /// Whether its moved anchors are extrapolated ([`ZoomOutOptions::reanchor_extrapolation`]).
    extrapolate: bool,
}

/// The passes `opts` asks for: the first with `k_start ... k_end` by `step`, then, when `anchored`,
/// [`ZoomOutOptions::reanchor_passes`] more by `reanchor_step`, each a descent throughout, the last at
/// [`ZoomOutOptions::reanchor_last_weight`] and without [`ZoomOutOptions::reanchor_extrapolation`].
fn pass_plans(source: &SpectralBasis, target: &SpectralBasis, opts: &ZoomOutOptions, anchored: bool) -> Result<Vec<PassPlan>> {
    let mut plans = vec![PassPlan {
        sizes: basis_sizes(source, target, opts)?,
        weight: opts.anchor_weight,
        descent_from: opts.descent_from,
        extrapolate: false,
    }];
    if anchored {
        let sizes = basis_sizes(source, target, &ZoomOutOptions { step: opts.reanchor_step, ..opts.clone() })?;
        for pass in 1..=opts.reanchor_passes {
            let last = pass == opts.reanchor_passes;
            let weight = if last { opts.reanchor_last_weight } else { opts.reanchor_weight };
            plans.push(PassPlan { sizes: sizes.clone(), weight, descent_from: 0, extrapolate: !last });
        }
    }
    Ok(plans)
}

/// Refines a pair of vertex maps, `forward` (for each source vertex a target vertex) and `backward` (for
/// each target vertex a source vertex), by ZoomOut. With [`ZoomOutOptions::bidirectional`] (the default)
/// every round uses one functional map for both directions, `C = (C_ST + C_TS^T) / 2`: the forward search
/// looks for `Phi_S C` among the target rows, the backward search for `Phi_T C^T` among the source rows.
/// Otherwise the two directions are refined independently, with the same results as two [`zoomout()`]
/// calls. `anchors` are given source to target ([`Anchors::source`] on the source); the backward search
/// uses them swapped; `descriptors` likewise ([`ZoomOutOptions::descriptor_weight`]).
///
/// Progress is reported as `(stage, round / rounds)`. Returns `(forward, backward)`.
///
/// # Errors
/// As [`zoomout()`], for either map.
#[allow(clippy::too_many_arguments)]
pub fn zoomout_pair(
    source: &SpectralBasis,
    target: &SpectralBasis,
    forward: &[usize],
    backward: &[usize],
    anchors: Option<Anchors>,
    descriptors: Option<Descriptors>,
    opts: &ZoomOutOptions,
    progress: &Progress,
    stage: &str,
) -> Result<(ZoomOutMap, ZoomOutMap)> {
    opts.check()?;
    check_map(forward, source.n, target.n, "forward map")?;
    check_map(backward, target.n, source.n, "backward map")?;
    let anchors = active_anchors(anchors, source.n, target.n, opts)?;
    // the forward search's descriptor term and the backward one's, the same term with the roles swapped
    let fwd_terms = active_descriptors(descriptors, source.n, target.n, opts)?.map(|d| DescriptorTerm {
        from: d.source,
        onto: d.target,
        dims: d.dims,
        used: d.dims,
        capped: d.capped,
        weight: opts.descriptor_weight,
        cap: opts.descriptor_cap.unwrap_or(f64::INFINITY),
    });
    let bwd_terms = fwd_terms.map(|t| DescriptorTerm { from: t.onto, onto: t.from, ..t });
    let passes = pass_plans(source, target, opts, anchors.is_some())?;
    let rounds: usize = passes.iter().map(|p| p.sizes.len()).sum();
    let (mut fwd, mut bwd) = (forward.to_vec(), backward.to_vec());
    let (mut fwd_embedding, mut bwd_embedding) = (Vec::new(), Vec::new());
    // the last round's functional maps of each direction, before the mean, to update from
    let (mut fwd_map, mut bwd_map) = (None, None);
    let mut done = 0;
    // the anchors of the previous pass, (source vertices', target vertices'); none: the given ones
    let mut moved: Option<(Vec<crate::math::Vec3>, Vec<crate::math::Vec3>)> = None;
    progress.report(stage, 0.0)?;
    for (index, pass) in passes.iter().enumerate() {
        // pass 0 looks from the given anchors; a later pass from where the previous one sent each vertex:
        // source vertex i from a_T[fwd[i]] among the a_T, target vertex j from a_S[bwd[j]] among the a_S
        if let Some(a) = anchors.filter(|_| index > 0) {
            let (before_s, before_t) = moved.as_ref().map_or((a.source, a.target), |(s, t)| (&s[..], &t[..]));
            moved = Some(both(
                || moved_anchors(&fwd, a.target, before_s, &source.neighbours, opts, pass.extrapolate),
                || moved_anchors(&bwd, a.source, before_t, &target.neighbours, opts, pass.extrapolate),
            ));
        }
        let (fwd_looks, bwd_looks) = match (anchors, &moved) {
            (Some(a), Some((from_s, from_t))) => (Some((&from_s[..], a.target)), Some((&from_t[..], a.source))),
            (Some(a), None) => (Some((a.source, a.target)), Some((a.target, a.source))),
            (None, _) => (None, None),
        };
        // past the first `descriptor_extra_passes` passes only the capped columns count
        let (fwd_terms, bwd_terms) = match index < opts.descriptor_extra_passes {
            true => (fwd_terms, bwd_terms),
            false => (fwd_terms.map(DescriptorTerm::capped_only), bwd_terms.map(DescriptorTerm::capped_only)),
        };
        for &k in &pass.sizes {
            // the previous round's embeddings (n x k each) are not needed any more: freed before this round's
            // gathered rows and embeddings are made, so that at most two such buffers live at once
            drop((std::mem::take(&mut fwd_embedding), std::mem::take(&mut bwd_embedding)));
            let (st, ts) = both(
                || RoundFunctionalMap::next(fwd_map.take(), source, target, &fwd, k),
                || RoundFunctionalMap::next(bwd_map.take(), target, source, &bwd, k),
            );
            let (mut c_st, mut c_ts) = (st.matrix().to_vec(), ts.matrix().to_vec());
            (fwd_map, bwd_map) = (Some(st), Some(ts));
            if opts.bidirectional {
                // entry (r, q) of C_ST and entry (q, r) of C_TS both become their mean (each is read only here)
                for r in 0..k {
                    for q in 0..k {
                        let mean = 0.5 * (c_st[r * k + q] + c_ts[q * k + r]);
                        c_st[r * k + q] = mean;
                        c_ts[q * k + r] = mean;
                    }
                }
            }
            (fwd_embedding, bwd_embedding) = both(|| embed(source, &c_st, k), || embed(target, &c_ts, k));
            let descent = k >= pass.descent_from;
            let (fwd_reverse, bwd_reverse) = match opts.symmetric_search && opts.bidirectional {
                true => (Some(Reverse { from: source, embedding: &bwd_embedding }), Some(Reverse { from: target, embedding: &fwd_embedding })),
                false => (None, None),
            };
            RowSearch { onto: target, anchors: fwd_looks, w: pass.weight, embedding: &fwd_embedding, reverse: fwd_reverse, k, descriptors: fwd_terms }
                .run(descent, &mut fwd);
            RowSearch { onto: source, anchors: bwd_looks, w: pass.weight, embedding: &bwd_embedding, reverse: bwd_reverse, k, descriptors: bwd_terms }
                .run(descent, &mut bwd);
            done += 1;
            progress.report(stage, done as f64 / rounds as f64)?;
        }
    }
    let k = *passes.last().and_then(|p| p.sizes.last()).expect("at least one round");
    let (changed_fwd, changed_bwd) = (changed_fraction(&fwd, forward), changed_fraction(&bwd, backward));
    Ok((
        ZoomOutMap { vertices: fwd, k, embedding: fwd_embedding, changed: changed_fwd },
        ZoomOutMap { vertices: bwd, k, embedding: bwd_embedding, changed: changed_bwd },
    ))
}

/// The anchors of a re-anchored pass for the vertices of one mesh: vertex `v` at `onto[map[v]]`, the anchor
/// of the vertex the previous pass sent it to, [`smoothed`] over the mesh (`neighbours`), then, for a pass
/// that `extrapolate`s, moved on by [`ZoomOutOptions::reanchor_extrapolation`] times the step from `before`
/// (the anchors the previous pass was held to, one per vertex) and scaled back to its length before that.
fn moved_anchors(
    map: &[usize],
    onto: &[crate::math::Vec3],
    before: &[crate::math::Vec3],
    neighbours: &[Vec<usize>],
    opts: &ZoomOutOptions,
    extrapolate: bool,
) -> Vec<crate::math::Vec3> {
    let mut moved = smoothed(map.iter().map(|&j| onto[j]).collect(), neighbours, opts.reanchor_smoothing);
    let beta = opts.reanchor_extrapolation;
    if extrapolate && beta > 0.0 {
        for (m, &b) in moved.iter_mut().zip(before) {
            let further = *m + (*m - b) * beta;
            let length = further.length();
            if length > 0.0 {
                *m = further * (m.length() / length);
            }
        }
    }
    moved
}

/// `rounds` rounds of [`ZoomOutOptions::reanchor_smoothing`] of `positions` (one per vertex of the mesh
/// whose vertex `neighbours` are given): each becomes the mean of itself and its neighbours, scaled back to
/// its length before the round (left as the mean where either length is 0).
fn smoothed(mut positions: Vec<crate::math::Vec3>, neighbours: &[Vec<usize>], rounds: usize) -> Vec<crate::math::Vec3> {
    for _ in 0..rounds {
        positions = positions
            .iter()
            .zip(neighbours)
            .map(|(&p, around)| {
                let mean = around.iter().fold(p, |sum, &n| sum + positions[n]) / (around.len() + 1) as f64;
                let length = mean.length();
                if length > 0.0 { mean * (p.length() / length) } else { mean }
            })
            .collect();
    }
    positions
}

/// Runs `query(i, &mut current[i])` for every `i`, natively (feature `parallel`) on the thread pool: each
/// query is independent of the others, so the answer is the same serially and in parallel.
fn each_query(current: &mut [usize], query: impl Fn(usize, &mut usize) + Sync + Send) {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        current.par_iter_mut().enumerate().for_each(|(i, t)| query(i, t));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    current.iter_mut().enumerate().for_each(|(i, t)| query(i, t));
}

/// Fails unless `map` has `from_n` entries, each below `onto_n`.
fn check_map(map: &[usize], from_n: usize, onto_n: usize, what: &str) -> Result<()> {
    let bad = |message: String| Err(crate::Error::InvalidOption { name: "zoomout", message });
    if map.len() != from_n {
        return bad(format!("{what} has {} entries for {from_n} vertices", map.len()));
    }
    if let Some(&j) = map.iter().find(|&&j| j >= onto_n) {
        return bad(format!("{what} points to vertex {j} of {onto_n}"));
    }
    Ok(())
}

/// The anchors to use (`None` at weight 0), after checking their lengths (`n_s` source, `n_t` target).
fn active_anchors<'a>(anchors: Option<Anchors<'a>>, n_s: usize, n_t: usize, opts: &ZoomOutOptions) -> Result<Option<Anchors<'a>>> {
    match anchors {
        Some(a) if opts.anchor_weight > 0.0 => {
            if a.source.len() != n_s || a.target.len() != n_t {
                return Err(crate::Error::InvalidOption {
                    name: "zoomout",
                    message: format!("anchors for {} / {} vertices, bases of {n_s} / {n_t}", a.source.len(), a.target.len()),
                });
            }
            Ok(Some(a))
        }
        _ => Ok(None),
    }
}

/// `descriptors` when the descriptor term is on (`opts.descriptor_weight > 0`), checked against the
/// bases' sizes.
fn active_descriptors<'a>(descriptors: Option<Descriptors<'a>>, n_s: usize, n_t: usize, opts: &ZoomOutOptions) -> Result<Option<Descriptors<'a>>> {
    match descriptors {
        Some(d) if opts.descriptor_weight > 0.0 => {
            if d.dims == 0 || d.capped > d.dims || d.source.len() != n_s * d.dims || d.target.len() != n_t * d.dims {
                return Err(crate::Error::InvalidOption {
                    name: "zoomout",
                    message: format!(
                        "descriptors of {} / {} values in {} columns ({} capped), bases of {n_s} / {n_t} vertices",
                        d.source.len(),
                        d.target.len(),
                        d.dims,
                        d.capped
                    ),
                });
            }
            Ok(Some(d))
        }
        _ => Ok(None),
    }
}

/// The basis size of every round: `k_start, k_start + step, ...`, up to `k_end` clamped to both bases.
fn basis_sizes(source: &SpectralBasis, target: &SpectralBasis, opts: &ZoomOutOptions) -> Result<Vec<usize>> {
    let k_max = opts.k_end.min(source.k).min(target.k);
    if k_max == 0 {
        return Err(crate::Error::InvalidOption { name: "zoomout", message: "empty spectral basis".into() });
    }
    let mut sizes = Vec::new();
    let mut k = opts.k_start.min(k_max);
    loop {
        sizes.push(k);
        if k >= k_max {
            return Ok(sizes);
        }
        k = (k + opts.step).min(k_max);
    }
}

/// Fraction of entries of `now` that differ from `before` (same length).
fn changed_fraction(now: &[usize], before: &[usize]) -> f64 {
    now.iter().zip(before).filter(|(a, b)| a != b).count() as f64 / before.len().max(1) as f64
}

/// The second residual of a symmetric search ([`ZoomOutOptions::symmetric_search`]): the searching
/// vertices' own spectral coordinates (`from`'s first `k`) against the other direction's embedding of each
/// candidate (row-major `onto.n x k`, the `Phi C` of the map from `onto`).
#[derive(Clone, Copy)]
struct Reverse<'a> {
    from: &'a SpectralBasis,
    embedding: &'a [f64],
}

/// The descriptor term of one direction's search ([`ZoomOutOptions::descriptor_weight`]): `from`'s row
/// `i` against `onto`'s row `j` (row-major, `dims` columns each), times `weight` (before the `sqrt 2` of a
/// search by both residuals), counting the first `used` columns; a descent counts at most `cap` of the
/// squared difference of the first `capped` columns ([`ZoomOutOptions::descriptor_cap`], infinite when
/// off) and the whole of the rest.
#[derive(Clone, Copy)]
struct DescriptorTerm<'a> {
    from: &'a [f64],
    onto: &'a [f64],
    dims: usize,
    /// The leading columns counted (`capped <= used <= dims`).
    used: usize,
    capped: usize,
    weight: f64,
    cap: f64,
}

impl DescriptorTerm<'_> {
    /// The same term counting only the capped columns.
    fn capped_only(self) -> Self {
        Self { used: self.capped, ..self }
    }

    /// `min(capped columns' |from[i] - onto[j]|^2, cap)` plus the rest's, unweighted, each part summed
    /// column by column in order.
    fn squared(&self, i: usize, j: usize) -> f64 {
        let d = self.dims;
        let u = self.used;
        let pairs = || self.from[i * d..i * d + u].iter().zip(&self.onto[j * d..j * d + u]).map(|(a, b)| (a - b) * (a - b));
        let capped = pairs().take(self.capped).sum::<f64>().min(self.cap);
        if self.capped >= u {
            capped
        } else {
            capped + pairs().skip(self.capped).sum::<f64>()
        }
    }
}

/// One map's search in one round: for every row `i` of `embedding` (row-major, `k` columns), the row of
/// `onto`'s first `k` spectral coordinates nearest to it, extended by the anchor positions `(from, onto)`
/// times `w` when given. With `reverse`, row `i` is extended by `reverse.from`'s coordinates of vertex `i`
/// and `onto`'s row `j` by `reverse.embedding`'s row `j`, and the anchor weight by `sqrt 2`: the nearest row
/// by the mean of the two spectral residuals plus the anchor term. With `descriptors`, the descriptor
/// term is added (its weight also grown by `sqrt 2` with `reverse`).
struct RowSearch<'a> {
    onto: &'a SpectralBasis,
    anchors: Option<(&'a [crate::math::Vec3], &'a [crate::math::Vec3])>,
    w: f64,
    embedding: &'a [f64],
    reverse: Option<Reverse<'a>>,
    k: usize,
    descriptors: Option<DescriptorTerm<'a>>,
}

impl RowSearch<'_> {
    /// Runs the search, exact or (`descent`) by descent on `onto`'s mesh ([`ZoomOutOptions::descent_from`]);
    /// `current` holds the previous answer (a start for the search) and receives the new one.
    fn run(&self, descent: bool, current: &mut [usize]) {
        let w = if self.reverse.is_some() { self.w * std::f64::consts::SQRT_2 } else { self.w };
        if descent {
            self.descend(w, current)
        } else {
            self.exact(w, current)
        }
    }

    /// The exact search (a k-d tree over `onto`'s extended rows), anchor weight `w`.
    fn exact(&self, w: f64, current: &mut [usize]) {
        let &Self { onto, anchors, embedding, reverse, k, descriptors, .. } = self;
        // the descriptors' weight, grown by sqrt 2 as the anchors' with the reverse residual
        let wd = descriptors.map_or(0.0, |t| if reverse.is_some() { t.weight * std::f64::consts::SQRT_2 } else { t.weight });
        let extra = if anchors.is_some() { 3 } else { 0 } + descriptors.map_or(0, |t| t.used);
        let d = k + extra + if reverse.is_some() { k } else { 0 };
        let mut points = Vec::with_capacity(onto.n * d);
        // the anchor coordinates first: a far candidate is then rejected at the distance's first early-exit
        // check, after the first group of 8 coordinates (squared_distance)
        for v in 0..onto.n {
            if let Some((_, a)) = anchors {
                points.extend((w * a[v]).to_array());
            }
            if let Some(t) = descriptors {
                points.extend(t.onto[v * t.dims..v * t.dims + t.used].iter().map(|x| wd * x));
            }
            points.extend_from_slice(onto.row(v, k));
            if let Some(r) = reverse {
                points.extend_from_slice(&r.embedding[v * k..(v + 1) * k]);
            }
        }
        let tree = KdTree::new(&points, d);
        let query = |i: usize, t: &mut usize| {
            let mut q = Vec::with_capacity(d);
            if let Some((a, _)) = anchors {
                q.extend((w * a[i]).to_array());
            }
            if let Some(t) = descriptors {
                q.extend(t.from[i * t.dims..i * t.dims + t.used].iter().map(|x| wd * x));
            }
            q.extend_from_slice(&embedding[i * k..(i + 1) * k]);
            if let Some(r) = reverse {
                q.extend_from_slice(r.from.row(i, k));
            }
            if let Some((j, _)) = tree.nearest(&q, Some(*t)) {
                *t = j;
            }
        };
        each_query(current, query);
    }

    /// The descent from `current` on `onto`'s mesh, anchor weight `w`.
    fn descend(&self, w: f64, current: &mut [usize]) {
        let &Self { onto, anchors, embedding, reverse, k, descriptors, .. } = self;
        let w2 = w * w;
        // the descriptors' squared weight, doubled as the anchors' with the reverse residual
        let wd2 = descriptors.map_or(0.0, |t| t.weight * t.weight * if reverse.is_some() { 2.0 } else { 1.0 });
        let query = |i: usize, t: &mut usize| {
            let q = &embedding[i * k..(i + 1) * k];
            // `offset + |q - row j|^2`, stopping once above `bound` (a rejected neighbour)
            let dist = |j: usize, bound: f64| {
                let mut offset = match anchors {
                    Some((from, to)) => w2 * (from[i] - to[j]).length_squared(),
                    None => 0.0,
                };
                if let Some(t) = descriptors {
                    offset += wd2 * t.squared(i, j);
                }
                let forward = squared_distance(q, onto.row(j, k), offset, bound);
                match reverse {
                    Some(r) if forward <= bound => squared_distance(r.from.row(i, k), &r.embedding[j * k..(j + 1) * k], forward, bound),
                    _ => forward,
                }
            };
            let (mut at, mut best) = (*t, dist(*t, f64::INFINITY));
            // Every vertex looked at so far and not moved to (or moved away from) is at least as far as
            // `best`, which only falls: it cannot win a later comparison (`d < best`), so it is not looked at
            // again. The same answer as looking again, with fewer rows loaded: consecutive vertices of a
            // descent share two neighbours on a triangle mesh. Once the list is full, the vertices past it
            // are looked at again (still the same answer).
            let mut seen = SeenVertices::new(at);
            loop {
                let mut next = at;
                for &j in &onto.neighbours[at] {
                    if !seen.insert(j) {
                        continue;
                    }
                    let d = dist(j, best);
                    if d < best {
                        (next, best) = (j, d);
                    }
                }
                if next == at {
                    break;
                }
                at = next;
            }
            *t = at;
        };
        each_query(current, query);
    }
}

/// The vertices one descent ([`RowSearch::descend`]) has looked at: a short list on the stack, as a descent
/// moves a few edges and looks at a few dozen vertices at most.
struct SeenVertices {
    list: [usize; SeenVertices::CAPACITY],
    len: usize,
}

impl SeenVertices {
    /// Vertices remembered; past them [`SeenVertices::insert`] reports every vertex as new.
    const CAPACITY: usize = 48;

    /// A list holding `start`.
    fn new(start: usize) -> Self {
        let mut list = [0; Self::CAPACITY];
        list[0] = start;
        Self { list, len: 1 }
    }

    /// `false` when `v` is in the list; otherwise adds it while there is room and returns `true`.
    fn insert(&mut self, v: usize) -> bool {
        if self.list[..self.len].contains(&v) {
            return false;
        }
        if self.len < Self::CAPACITY {
            self.list[self.len] = v;
            self.len += 1;
        }
        true
    }
}

/// `Phi_S[:, :k] C`, row-major `n_S x k`.
fn embed(source: &SpectralBasis, c: &[f64], k: usize) -> Vec<f64> {
    let phi = MatRef::from_row_major_slice(&source.rows, source.n, source.k).subcols(0, k);
    let cm = MatRef::from_row_major_slice(c, k, k);
    let mut e = vec![0.0; source.n * k];
    dense_product(MatMut::from_row_major_slice_mut(&mut e, source.n, k), Accum::Replace, phi, cm, 1.0);
    e
}

/// Each of `vertices` as a surface point of `mesh`: the first face (in file order) that has it as a corner,
/// weight 1 on that corner; face 0 for a vertex in no face (never for a validated mesh).
pub fn vertex_points(vertices: &[usize], mesh: &TriMesh) -> Vec<SurfacePoint> {
    let mut corner: Vec<Option<(usize, usize)>> = vec![None; mesh.vertex_count()];
    for (f, face) in mesh.faces.iter().enumerate() {
        for (c, &v) in face.iter().enumerate() {
            if let Some(slot) = corner.get_mut(v) {
                slot.get_or_insert((f, c));
            }
        }
    }
    vertices
        .iter()
        .map(|&v| match corner.get(v).copied().flatten() {
            Some((face, c)) => {
                let mut bary = [0.0; 3];
                bary[c] = 1.0;
                SurfacePoint { face, bary }
            }
            None => SurfacePoint { face: 0, bary: [1.0, 0.0, 0.0] },
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    /// The descent as it was written before [`SeenVertices`]: every neighbour but the one it came from is
    /// looked at in every step. Returns the end vertex and how many different vertices were looked at.
    fn plain_descent(search: &RowSearch, w: f64, start: usize, i: usize) -> (usize, usize) {
        let (k, w2) = (search.k, w * w);
        let dist = |j: usize, bound: f64| {
            let offset = search.anchors.map_or(0.0, |(from, to)| w2 * (from[i] - to[j]).length_squared());
            let forward = squared_distance(&search.embedding[i * k..(i + 1) * k], search.onto.row(j, k), offset, bound);
            match search.reverse {
                Some(r) if forward <= bound => squared_distance(r.from.row(i, k), &r.embedding[j * k..(j + 1) * k], forward, bound),
                _ => forward,
            }
        };
        let (mut at, mut best, mut came_from) = (start, dist(start, f64::INFINITY), usize::MAX);
        let mut looked_at = std::collections::BTreeSet::from([start]);
        loop {
            let mut next = at;
            for &j in &search.onto.neighbours[at] {
                if j != came_from {
                    looked_at.insert(j);
                    let d = dist(j, best);
                    if d < best {
                        (next, best) = (j, d);
                    }
                }
            }
            if next == at {
                return (at, looked_at.len());
            }
            (came_from, at) = (at, next);
        }
    }

    #[test]
    fn the_descent_that_skips_seen_vertices_ends_where_the_plain_descent_ends() {
        // smooth coordinates on a sphere (long descents from random starts, some looking at more vertices
        // than the list holds), with anchors and the reverse residual; every end vertex must be the plain
        // descent's
        let mesh = crate::mesh::generate::icosphere(4);
        let n = mesh.vertex_count();
        let k = 12;
        let coords = |p: Vec3, turn: f64| -> Vec<f64> {
            let q = Vec3::new(p.x * turn.cos() - p.y * turn.sin(), p.x * turn.sin() + p.y * turn.cos(), p.z);
            (0..k).map(|c| match c % 4 { 0 => q.x, 1 => q.y, 2 => q.z, _ => q.x * q.y } * (1.0 + c as f64 / 4.0)).collect()
        };
        let basis = |turn: f64| SpectralBasis {
            n,
            k,
            rows: mesh.positions.iter().flat_map(|&p| coords(p, turn)).collect(),
            mass_rows: vec![0.0; n * k],
            neighbours: mesh.vertex_neighbours(),
        };
        let (onto, from) = (basis(0.0), basis(0.3));
        let embedding: Vec<f64> = mesh.positions.iter().flat_map(|&p| coords(p, 0.25)).collect();
        let reverse_embedding: Vec<f64> = mesh.positions.iter().flat_map(|&p| coords(p, -0.28)).collect();
        let anchors: Vec<Vec3> = mesh.positions.iter().map(|&p| p * 0.9).collect();
        let mut state = 0x9e3779b97f4a7c15u64;
        let starts: Vec<usize> = (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state % n as u64) as usize
            })
            .collect();
        for (with_anchors, with_reverse) in [(false, false), (true, false), (false, true), (true, true)] {
            let search = RowSearch {
                onto: &onto,
                anchors: with_anchors.then_some((&anchors[..], &mesh.positions[..])),
                w: 0.5,
                embedding: &embedding,
                reverse: with_reverse.then_some(Reverse { from: &from, embedding: &reverse_embedding }),
                k,
                descriptors: None,
            };
            let mut ends = starts.clone();
            search.run(true, &mut ends);
            let w = if with_reverse { 0.5 * std::f64::consts::SQRT_2 } else { 0.5 };
            let moved = ends.iter().zip(&starts).filter(|(a, b)| a != b).count();
            assert!(moved > n / 2, "the starts should be far from the ends: {moved} of {n} moved");
            let mut past_capacity = 0;
            for (i, (&end, &start)) in ends.iter().zip(&starts).enumerate() {
                let (plain_end, looked_at) = plain_descent(&search, w, start, i);
                assert_eq!(end, plain_end, "vertex {i} (anchors {with_anchors}, reverse {with_reverse})");
                past_capacity += usize::from(looked_at > SeenVertices::CAPACITY);
            }
            assert!(past_capacity > 0, "no descent looked at more than {} vertices", SeenVertices::CAPACITY);
        }
    }

    #[test]
    fn the_seen_list_reports_repeats_until_it_is_full() {
        let mut seen = SeenVertices::new(7);
        assert!(!seen.insert(7));
        assert!(seen.insert(3) && !seen.insert(3));
        for v in 100..100 + SeenVertices::CAPACITY {
            assert!(seen.insert(v));
        }
        // past the capacity nothing more is remembered: the vertex comes back as new
        assert!(seen.insert(100 + SeenVertices::CAPACITY));
        assert!(!seen.insert(100) && !seen.insert(3));
    }
}
