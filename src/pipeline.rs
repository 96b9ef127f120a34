//! The whole matching pipeline behind one entry point: [`run`].
//!
//! Stages: validate -> sphere map (both meshes) -> HKS (both) -> SO(3) rotation candidates -> Horn-Schunck
//! registration of every candidate on the coarse levels, the one whose map best carries the shapes'
//! extremities onto each other (or with the smallest residual; [`SelectionCriterion`]) finished -> forward and
//! backward maps by nearest point on the registered spheres -> spectral refinement of both maps (ZoomOut,
//! [`Refinement`]; beyond the base method). Progress is reported through [`Progress`] as
//! `(stage, fraction)`; cancelling returns [`Error::Cancelled`]. The result depends only on the inputs and
//! the options: there is no hidden randomness and no dependence on thread scheduling.

use std::future::Future;
use std::task::{Context, Poll, Waker};

use serde::{Deserialize, Serialize};

use crate::align::{self, AlignOptions, RotationCandidate};
use crate::candidate_selection::{extremity_mismatch, rigid_signal_correlation, signal_correlation, signal_extremities, DistortionProbe, EXTREMITY_RADIUS};
use crate::clock::StageTimer;
use crate::hks::{HksOptions, HksSolver};
use crate::landmarks::{geodesic_channels, matched_extremities};
use crate::math::{Mat3, Real, Vec3};
use crate::mesh::validate;
use crate::nearest_point::{MeshLocator, SurfacePoint};
use crate::optical_flow::pyramid::FlowProblem;
use crate::optical_flow::{self, GridKind, RegistrationOptions};
use crate::operators::eigen::EigenPairs;
use crate::operators::{smoothed_mean_curvature, CURVATURE_SMOOTHING};
use crate::refine::{self, Anchors, Descriptors, SpectralBasis, ZoomOutOptions};
use crate::sphere::count_inverted;
use crate::sphere::{sphere_map, SphereDiagnostics, SphereMapOptions};
use crate::{Error, Progress, Result, TriMesh};

/// Which grid the optical flow runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Grid {
    /// Cube map of extended faces (the seed paper's method; default).
    #[default]
    Cube,
    /// Equirectangular grid (the base method, kept for comparison).
    Equirect,
}

/// Where the Horn-Schunck flow solves run (see [`FlowEngine`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FlowDevice {
    /// A hardware GPU adapter when one exists, else the CPU kernel: a software adapter (lavapipe,
    /// SwiftShader, WARP) is slower than the CPU kernel (measured: lavapipe 393 ms vs CPU 180 ms per
    /// 6 x 128^2 x 4 solve), so it is not used. When the GPU fails mid-run (device lost, validation error, a
    /// buffer beyond the device's limits, a timeout) the run finishes on the CPU kernel from the same state,
    /// with a notice in the report.
    #[default]
    Auto,
    /// Any GPU adapter, software ones included. [`Error::Gpu`] when there is none, and when the GPU fails
    /// mid-run (no fallback: the caller asked for the GPU).
    Gpu,
    /// CPU reference kernel.
    Cpu,
}

/// User-facing options of a match. Every field has a default; JSON keys are the field names, and unknown
/// keys are an error (so a typo never silently falls back to a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchOptions {
    /// Registration grid. Default `cube`.
    pub grid: Grid,
    /// Flow device ([`FlowDevice`]). Default `auto` (a hardware GPU where one exists, else the CPU kernel).
    pub flow: FlowDevice,
    /// Image size per registration level, coarse to fine, pixels per side. Default `[16, 32, 64, 128]`.
    pub levels: Vec<usize>,
    /// Horn-Schunck smoothness alpha (normalised signal units per pixel). Default 1.0 (measured with the
    /// 0.1 sphere distortion below, mean NGE: cat-01->05 0.048 vs 0.050 at 0.5, lion-01->05 0.041 vs 0.046,
    /// lion-03->07 0.066; docs/registration.md section 5).
    pub alpha: f32,
    /// Flow solves per level (each followed by advection and re-sampling). Default 6.
    pub solves_per_level: usize,
    /// Eigenpairs for the heat kernel signature. Default 100 (METHOD.md's 200 change nothing at the default
    /// times: `exp(-lambda_100 t)` is below 1e-4 at t = 0.0075 on unit-area shapes). Under the ZoomOut
    /// refinement [`prepare`] solves for `max(hks_eigenpairs, zoomout.k_end)` (200 by default) in one
    /// eigensolve and the channels use the first `hks_eigenpairs`; without it, `hks_eigenpairs` are solved for
    /// (the eigensolve of 100 takes about a third of the time of 200's).
    pub hks_eigenpairs: usize,
    /// HKS times on the unit-area shape (dimensionless). Default `[0.0625, 0.03, 0.015, 0.0075]`: measured
    /// stable between poses (docs/registration.md); METHOD.md's coarse times 1 and 0.5 are dominated by
    /// `phi_1^2` and differ between Sumner cat poses by more than their variance.
    pub hks_times: Vec<f64>,
    /// Number of the coarsest HKS times used for the rotational alignment. Default 3.
    pub align_channels: usize,
    /// Spherical-harmonic bandwidth of the rotational alignment. Default 64.
    pub bandwidth: usize,
    /// Most rotation candidates registered (best kept). Default 4.
    pub max_candidates: usize,
    /// Also register the best alignment candidate turned by 180 deg about each principal axis of the
    /// target sphere weighted by the finest HKS channel ([`crate::align::half_turn_candidates`]; up to 3
    /// more candidates, beyond `max_candidates`, none within 15 deg of another), for the front-to-back half
    /// turns that the correlation does not offer, each only if it passes the gate
    /// [`MatchOptions::half_turn_margin`]. Default true: on TOSCA-5k it mends the 3 wrong matches with a
    /// single alignment candidate (all 273 pairs 0.034 -> 0.029 mean NGE, none worse by more than 0.002;
    /// docs/bench.md, docs/registration.md sections 15-16); with the first gate it registers 2.0 candidates
    /// per pair instead of 1.5 without half turns (4.3 ungated), none more on cat-01 -> cat-05, and the
    /// second ([`MatchOptions::half_turn_coarse_margin`]) leaves 100 of the 228 registered out of the
    /// selection.
    pub half_turns: bool,
    /// Also register the best alignment candidate turned by +90 and -90 deg about each of the same weighted
    /// principal axes ([`crate::align::quarter_turn_candidates`]; up to 6 more candidates, none within 15
    /// deg of another), for turns about a body's long axis that neither the correlation nor the half turns
    /// offer. They pass the same two gates as the half turns ([`MatchOptions::half_turn_margin`],
    /// [`MatchOptions::half_turn_coarse_margin`]) and are counted with them in
    /// [`MatchReport::half_turns_dropped`]. A quarter turn the selection's curvature score prefers is kept
    /// only when the geodesic distortion of its refined maps
    /// ([`crate::candidate_selection::DistortionProbe`], the same refined maps) is the smallest of the
    /// candidates scored too; otherwise the best other candidate is ([`MatchReport::quarter_turn_refused`]).
    /// Default false (docs/registration.md section 29). On TOSCA-5k michael11 -> michael16, where no
    /// alignment candidate and no half turn is right, the +90 deg turn about the first axis is 11 deg from
    /// the rotation that best carries the ground truth, and both scores prefer it (mean NGE 0.444 -> 0.025
    /// end to end, with `half_turn_coarse_margin` 0.25: its coarse curvature correlation is 0.208 below the
    /// largest). On the quadrupeds the curvature correlations (about 0.5) are too weak to choose among the
    /// turns: without the distortion's witness, cat10 -> cat9 kept a wrong quarter turn (0.020 -> 0.431) and
    /// cat1 -> cat6 too (0.028 -> 0.203); with it both keep their default maps. Over the other TOSCA test
    /// pairs the curvature changes no pick; over the 144 Sumner pairs it prefers a quarter turn on 6, and
    /// the distortion refuses all 6 (0.12-0.22 against 0.06-0.07). It costs the registration of every turn
    /// past the first gate (michael4 -> michael8: about 1.4x the time, the same map; on Sumner 59 of 144
    /// pairs, cat-01 -> cat-05 among them), and it was not run end to end over the benchmark, so it stays
    /// off.
    pub quarter_turns: bool,
    /// Gate of the half turns ([`MatchOptions::half_turns`]), dimensionless: a half turn is registered only
    /// when its rigid curvature correlation ([`crate::candidate_selection::rigid_signal_correlation`] of the
    /// smoothed mean curvature, before any registration) is at least the best alignment candidate's minus
    /// this margin; the others are dropped unregistered (counted in [`MatchReport::half_turns_dropped`]).
    /// Correlations lie in `[-1, 1]`, so 2 or more keeps every half turn. Default 0.25 (measured in
    /// docs/registration.md section 16: the half turns that mend wrong matches were 0.115-0.158 below the
    /// best, those of cat-01 -> cat-05 0.57-0.80 below).
    pub half_turn_margin: f64,
    /// Second gate of the half turns, after the coarse selection levels, dimensionless (only with the
    /// selection [`SelectionCriterion::RefinedCurvature`]): a registered half turn whose curvature
    /// correlation through the coarse maps' nearest vertices is more than this margin below the largest of
    /// any candidate is left out of the selection, unrefined; when one candidate is left, it is kept without
    /// refining any maps. Default 0.15 (docs/registration.md section 16: over the 228 half turns the first
    /// gate keeps on TOSCA and Sumner, the 3 the selection keeps were 0.039-0.085 below; 0.15 leaves out 100
    /// and changes no pair's choice).
    pub half_turn_coarse_margin: f64,
    /// Horn-Schunck alpha per level, coarse to fine (the last value repeats); empty = `alpha` at every
    /// level. Default empty.
    pub alpha_per_level: Vec<f32>,
    /// Largest vertex step per solve, in mean incident edge lengths on the sphere. Default 3 (measured
    /// better than 1 on Sumner cat and the sample pair; docs/registration.md).
    pub max_step: f64,
    /// Symmetric advection (source +V/2, target -V/2) instead of moving the source alone. Default true.
    pub symmetric: bool,
    /// Jacobi iterations per flow solve. Default 50.
    pub iterations: usize,
    /// Per-level channel weights (`[level][channel]`, one weight per HKS time, the last row repeats; empty
    /// = all 1). Default empty.
    pub channel_weights: Vec<Vec<f64>>,
    /// Number of coarse levels on which every rotation candidate is registered before one is kept (by
    /// [`MatchOptions::selection`]) and finished alone (0 or >= the number of levels = register every
    /// candidate at every level, then choose). Default 2.
    pub selection_levels: usize,
    /// How registration and alignment channels are made from the HKS. Default `log_hks`.
    pub channels: ChannelKind,
    /// How the rotation candidate to finish is chosen after the selection levels ([`SelectionCriterion`]).
    /// Default `refined_curvature`.
    pub selection: SelectionCriterion,
    /// Nudged copies of each close rotation candidate that score it again (only under
    /// [`SelectionCriterion::RefinedCurvature`] when two or more candidates' curvature correlations lie
    /// within [`MatchOptions::selection_nudge_margin`] of the largest): each copy starts from the
    /// candidate's rotation turned by [`MatchOptions::selection_nudge_degrees`] about one of `n` fixed,
    /// evenly spread axes ([`nudge_rotations`]), is registered on the selection levels and scored like the
    /// candidate; the close candidates are then ranked by the mean of their `n + 1` scores, and the kept one
    /// goes on from its own, unnudged registration. 0 = off. Default 4: a single score moves by up to 0.013
    /// under a rigid motion of the input (docs/registration.md section 30), as much as the gaps of the close
    /// calls; section 31 measures the mean.
    pub selection_nudges: usize,
    /// Angle of each selection nudge ([`MatchOptions::selection_nudges`]), degrees, in (0, 30]. Default 1.
    pub selection_nudge_degrees: f64,
    /// Margin below the largest curvature correlation within which candidates count as close and are
    /// nudged ([`MatchOptions::selection_nudges`]), dimensionless, >= 0. Default 0.05 (22 of the 417
    /// Sumner and TOSCA-5k pairs have two candidates within it, 11 within 0.03; section 31).
    pub selection_nudge_margin: f64,
    /// Margin below the largest nudged mean ([`MatchOptions::selection_nudges`]) within which the close
    /// candidates count as tied, dimensionless, >= 0 (0 = off): among two or more tied candidates the one of
    /// least extremity mismatch ([`crate::candidate_selection::extremity_mismatch`]) is kept, when the shapes
    /// have extremities. Default 0.002, set between measured cases (section 31), so only a tie well inside
    /// the means' own noise (their differences move by about 0.002-0.005 under rigid motions) is broken:
    /// Sumner cat-06 -> cat-08's two candidates' means lie -0.0006 ... +0.0049 apart (right minus wrong) on
    /// 7 copies (as given and 6 moved), the extremity mismatch 0.13-0.14 against 0.27, and the 4 copies within 0.002 go to
    /// the right one; at 0.005 TOSCA victoria2 -> victoria21 tied on one moved copy (means 0.0028 apart, the
    /// right one ahead) and the extremities chose the wrong candidate. No other close call of the 417 pairs
    /// as given is within 0.005.
    pub selection_tie_margin: f64,
    /// Rigid corrections after the selection levels: each folds the rigid part of the kept candidate's
    /// coarse registration into its rotation (the least-squares rotations of the source and of the target
    /// sphere from where they started to where the coarse flow moved them) and registers the coarse levels
    /// again from the corrected rotation; the last one goes on through every level. 0 = off. Default 1:
    /// on the first 16 + 16 Sumner pairs mean NGE cat 0.0331 -> 0.0311, lion 0.0358 -> 0.0313 (19 pairs
    /// better, 1 worse; docs/registration.md section 7), for the cost of the coarse levels once more. Needs
    /// `selection_levels` between 1 and the number of levels minus 1 (otherwise no correction is made).
    pub realign: usize,
    /// Polishing of the kept rotation (after `realign`): when the symmetric signal residual of its coarse
    /// registration (the first `selection_levels` levels, normalised channels, squared units) exceeds this
    /// gate, rounds of six turns about the target frame's axes by each of [`MatchOptions::polish_turns`] are
    /// registered through the coarse levels and the turn with the smallest residual, when below the current
    /// one, becomes the polished rotation. Both the kept and the polished rotation are then registered
    /// through every level and the one whose symmetric residual at the finest level is smaller is kept
    /// (on Sumner lion-06 -> 07 a turn lowers the coarse residual 0.592 -> 0.590 but ends at 0.528 against
    /// 0.495, p99 NGE 0.17 -> 0.42 when taken). `None` = off. Default 0.5 (docs/registration.md section
    /// 18): full runs, cube map, against `None`: Sumner cat mean NGE 0.0258 -> 0.0212 (border 0.0267 ->
    /// 0.0233, p99 over 0.15 on 12 -> 6 pairs), lion 0.0219 -> 0.0217, TOSCA 0.0261 -> 0.0256 (3 pairs far
    /// better, e.g. cat10 -> cat9 0.144 -> 0.044, one worse by 0.004); pairs below the gate (cat-01 -> 05 at
    /// 0.32, the built-in sample pair at 0.005) get the same maps at no cost. Cost above the gate: one coarse
    /// registration per turn (18 at the default turns) and one more full registration when a turn lowered
    /// the coarse residual, about 8-10 s per Sumner pair natively. Needs `selection_levels` between 1 and
    /// the number of levels minus 1.
    pub polish_gate: Option<f64>,
    /// Turn angles of the rotation polish ([`MatchOptions::polish_gate`]), degrees, one round each, each
    /// finite and positive. Default `[20, 10, 5]`.
    pub polish_turns: Vec<f64>,
    /// Area distortion (standard deviation over faces of the log area ratio, dimensionless) down to which the
    /// sphere map's authalic stage runs before registration ([`crate::sphere::AuthalicOptions`]'s
    /// `distortion_target`). Default 0.1, half the sphere map's own default: the flow converges much better
    /// on more evenly spread signals (mean NGE cat-01->05 0.080 -> 0.048, lion-03->07 0.077 -> 0.066 at
    /// alpha 1; docs/registration.md section 5), at about 0.2-1 s more per mesh. 0 runs the authalic stage to
    /// its other stopping rules.
    pub sphere_distortion: f64,
    /// Weight of each landmark channel relative to an HKS channel (1 each), 0 = no landmarks. When on, the
    /// extremities that the kept candidate's coarse registration carries onto each other
    /// ([`crate::landmarks::matched_extremities`]) become landmarks, the geodesic distance from each
    /// ([`crate::landmarks::geodesic_channels`]) is added as a channel to both shapes, and the registration
    /// starts again from the (corrected) rotation with them. Needs `selection_levels` between 1 and the
    /// number of levels minus 1. Default 0.
    pub landmark_weight: f64,
    /// Largest distance, units of sqrt(area), between a mapped extremity and its partner for the pair to
    /// become a landmark (both directions). Default [`crate::landmarks::LANDMARK_DISTANCE`] (0.1).
    pub landmark_distance: f64,
    /// Refinement of the dense maps after the registration ([`Refinement`]). Default `zoomout`.
    pub refinement: Refinement,
    /// Gate of the re-registration, degrees (finite, >= 0; only with the `zoomout` refinement). After the
    /// refinement, the rotation that best explains the refined maps (least squares over the sphere points
    /// of every pair `(i, T(i))` and `(B(j), j)`, both spheres as the sphere maps left them) is compared
    /// with the kept rotation. When it is more than this many degrees away, the registration runs again
    /// from it through every level (with the same channels as the restart), its maps are refined in the
    /// same way, and the new maps are kept when their round trip ([`Bijectivity::round_trip_mean`]) is
    /// shorter without their HKS agreement falling by more than
    /// [`MatchOptions::reregister_round_trip_hks_tolerance`], or when the shapes' signals agree clearly better through them
    /// ([`MatchOptions::reregister_curvature_rise`]). The refined maps see much of the rotation a far-off registration absorbed (Sumner
    /// lion-04 -> lion-06: 17 deg of its 27), and the flow does better from a nearer start. `None` = off.
    /// Default **5** (docs/registration.md section 24: over the full Sumner and TOSCA sets; the accurate
    /// pairs sit under it, cat-01 -> cat-05 at 1.9 deg, the built-in sample pair at 1.6).
    pub reregister_gate: Option<f64>,
    /// Most re-registrations of one match (1 ..= [`MAX_REREGISTER_ROUNDS`]; only with `reregister_gate`).
    /// A further one runs when the last one's maps were kept and the rotation they imply is still more than
    /// the gate away from the one they were registered from. Default 3 (section 24: Sumner cat-07 -> cat-05
    /// keeps two rounds, mean NGE 0.1196 -> 0.0685 -> 0.0179).
    pub reregister_rounds: usize,
    /// Rise of the curvature agreement through the maps that keeps re-registered maps whose round trip is
    /// not shorter (finite, >= 0; `None`: the round trip alone decides). The agreement is the correlation
    /// of the smoothed signed mean curvature (the candidate selection's signal,
    /// [`crate::operators::smoothed_mean_curvature`]) between each vertex and the vertex it maps to, the
    /// mean of both directions; the rise is new minus old, in correlation units. Such maps are kept only
    /// when the HKS agreement (the same correlation of each registration channel, averaged) falls by no
    /// more than [`MatchOptions::reregister_hks_tolerance`]. The round trip refuses maps that mend a
    /// far-off registration while their round trip grows (Sumner cat-05 -> cat-07: 0.0141 -> 0.0287, mean
    /// NGE 0.0924 -> 0.0176); a wrong part placement lowers both agreements, or the HKS one alone when the
    /// curvature rises (lion-03 -> lion-04: +0.17, HKS -0.16, p99 0.114 -> 0.493). Default **0.005**
    /// (docs/registration.md section 25).
    pub reregister_curvature_rise: Option<f64>,
    /// Largest fall of the HKS agreement through the maps (correlation units, finite, >= 0) with which
    /// [`MatchOptions::reregister_curvature_rise`] keeps re-registered maps. Default **0.01**
    /// (docs/registration.md section 25: the kept ones fell by at most 0.004, the wrong placements by 0.16
    /// and more; section 36: at 0.02 Sumner lion-05 -> lion-04 kept maps whose HKS agreement fell by
    /// 0.0189, mean NGE 0.0328 -> 0.0237 but p99 0.114 -> 0.247, a patch sent astray; every other kept
    /// fall over the 144 Sumner pairs and the 273 TOSCA test pairs was at most 0.0021).
    pub reregister_hks_tolerance: f64,
    /// Largest fall of the HKS agreement through the maps (correlation units, finite, >= 0) with which a
    /// shorter round trip keeps re-registered maps (`None`: a shorter round trip keeps them whatever their
    /// HKS agreement, the nineteenth session's rule). A start from halfway can end with a round trip a
    /// little shorter and a part sent to the wrong place: Sumner lion-07 -> lion-06, round trip 0.0127 ->
    /// 0.0123, HKS agreement 0.960 -> 0.831, curvature agreement 0.581 -> 0.532, mean NGE 0.0360 -> 0.0391
    /// and p99 0.119 -> 0.261. Default **0.02**, the bound [`MatchOptions::reregister_hks_tolerance`] had
    /// until section 36 (docs/registration.md section 27).
    pub reregister_round_trip_hks_tolerance: Option<f64>,
    /// Where each re-registration round starts, as fractions of the way from the kept rotation to the
    /// rotation the refined maps imply (each in `(0, 1]`, distinct, 1 ..= [`MAX_REREGISTER_STEPS`] of
    /// them; 1 = the implied rotation, 0.5 = halfway on the great arc between the two, slerp). Each is
    /// registered and refined; of those that pass the keep test of
    /// [`MatchOptions::reregister_gate`] against the round's first maps, the one with the highest
    /// curvature agreement ([`MapAgreement::curvature`]) is kept, the earlier one on a tie. Every start
    /// costs one registration per round over the gate. Default **`[1.0, 0.5]`** (docs/registration.md
    /// section 26: over the 60 Sumner pairs over the gate, 6 better by more than 0.001 and 1 worse, cat-06 ->
    /// cat-04 0.0357 -> 0.0193, p99 0.158 -> 0.080; neither start alone is right everywhere).
    pub reregister_steps: Vec<f64>,
    /// Fusion of a re-registered start whose refined maps fail the keep test with the round's first maps
    /// ([`crate::refine::map_fusion`]): where the two send a vertex more than this far apart (units of
    /// sqrt(area) of the shape mapped onto), patch by patch, the map that keeps the mesh's edge lengths
    /// better is taken, the start's maps elsewhere, and the fused maps take the test in the start's place.
    /// A start that passes on its own is left as it is. `None` = no fusion. Default **`Some(0.08)`**. A
    /// re-registered start is often better over most of the shape and sends one patch to its mirror part,
    /// where the first maps were right (Sumner lion-03 -> lion-04: a paw); docs/registration.md sections
    /// 40-42: at 0.15, of the 50 Sumner pairs with a failing start 6 better by more than 0.001 (lion class
    /// mean 0.0110 -> 0.0094) and 1 worse (lion-03 -> lion-07 0.0086 -> 0.0101); at 0.08 (the slide of the
    /// first maps is disputed too, patch by patch) 7 lion pairs better again than at 0.15, none worse (lion
    /// class 0.0091; lion-06 -> lion-04 p99 0.175 -> 0.149), no Sumner cat map changed and one TOSCA map
    /// (victoria23 -> victoria24 0.0159 -> 0.0163).
    pub reregister_fusion: Option<f64>,
    /// Parameters of the ZoomOut refinement of the returned maps ([`crate::refine::ZoomOutOptions`]).
    /// [`prepare`] solves for `max(hks_eigenpairs, zoomout.k_end)` eigenpairs when the refinement is
    /// `zoomout` (at most 2000). Default [`ZoomOutOptions::default`]: 20 ... 200 eigenfunctions by 20,
    /// anchored on the registered spheres, the search a descent on the mesh from 60 on, then six passes
    /// anchored on the previous pass's maps, smoothed and extrapolated (docs/registration.md sections 17
    /// and 19-23), every search by both directions' spectral residuals (section 35).
    pub zoomout: ZoomOutOptions,
    /// Weight of each HKS registration channel ([`MatchOptions::hks_times`]) in the refinement's descriptor
    /// term, relative to the curvature column ([`ZoomOutOptions::descriptor_weight`] weighs the whole
    /// descriptor): each channel standardised over both shapes together and clamped as the curvature is, then
    /// scaled by this (finite, >= 0; 0 = the curvature alone). The HKS columns are not capped
    /// ([`ZoomOutOptions::descriptor_cap`] bounds the curvature's alone) and count only in the first
    /// [`ZoomOutOptions::descriptor_extra_passes`] passes. The finer HKS channels tell a region the
    /// registration left far off from its true place (TOSCA cat1 -> cat9's head), where the curvature
    /// alone does not. Default **2** (docs/registration.md section 45: the 55 TOSCA cat pairs 0.0199 -> 0.0192 on
    /// the consistent rows, cat2 -> cat9 p99 0.165 -> 0.083; Sumner cat 0.0106 -> 0.0105, lion 0.0061 ->
    /// 0.0061).
    pub hks_descriptor_weight: f64,
    /// Gate of the thorough refinement (HKS agreement of the returned maps, [`MapAgreement::hks`],
    /// correlation units; `None` = off; only with the `zoomout` refinement and a positive
    /// [`ZoomOutOptions::descriptor_weight`]). When the maps the refinement (and re-registration) ends with
    /// agree less than this, the refinement runs again from the registration's nearest-vertex maps, every
    /// search of its first pass exact ([`ZoomOutOptions::descent_from`] past [`ZoomOutOptions::k_end`]) and
    /// the HKS columns at [`MatchOptions::thorough_hks_descriptor_weight`]; its maps are kept when their
    /// HKS agreement is higher and their curvature agreement ([`MapAgreement::curvature`]) is not lower.
    /// The first pass's descents stop in the valley the registration left a region in; the exact search
    /// finds the descriptors' better fit elsewhere (TOSCA cat1 -> cat9's head: mean NGE 0.0379 -> 0.0303,
    /// p99 0.217 -> 0.143, agreement 0.967 -> 0.979). It costs a second refinement with an exact first
    /// pass, so only pairs whose maps agree poorly pay it. Default **`Some(0.98)`** (docs/registration.md
    /// section 46: of the 284 TOSCA test pairs 6 under it, 5 kept, none worse by more than 0.001; no Sumner
    /// pair under it).
    pub thorough_gate: Option<f64>,
    /// Weight of each HKS channel in the thorough refinement's descriptor ([`MatchOptions::thorough_gate`];
    /// as [`MatchOptions::hks_descriptor_weight`], finite, >= 0). Default **3**.
    pub thorough_hks_descriptor_weight: f64,
    /// Parameters of the ZoomOut refinement inside the candidate selection
    /// ([`SelectionCriterion::RefinedCurvature`], [`SelectionCriterion::ExtremitiesOrRefinedDistortion`]):
    /// each candidate's coarse maps are refined with these before they are scored. Default
    /// [`selection_zoomout_default`]: 20 ... 100 by 10, exact search (the basis the selection was measured
    /// with, docs/registration.md sections 11-16).
    pub selection_zoomout: ZoomOutOptions,
}

/// The default of [`MatchOptions::selection_zoomout`]: one pass of 20 ... 100 eigenfunctions by 10, every
/// search exact and by the forward residual alone, anchor weight 5 (the refinement the selection was
/// measured with, docs/registration.md sections 11-16; the symmetric search of section 35 was not measured
/// in the selection), and no descriptor term: the selection scores each candidate by the curvature
/// agreement of these maps, which a search pulled by the curvature raises for every candidate alike
/// (docs/registration.md section 43: with it Sumner lion-06 -> lion-04 chose a wrong candidate, mean NGE
/// 0.388).
pub fn selection_zoomout_default() -> ZoomOutOptions {
    ZoomOutOptions {
        k_end: 100,
        step: 10,
        descent_from: usize::MAX,
        reanchor_passes: 0,
        symmetric_search: false,
        descriptor_weight: 0.0,
        ..ZoomOutOptions::default()
    }
}

/// How the dense maps are refined after the registration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Refinement {
    /// The maps of the registered spheres as they are (the base method).
    None,
    /// Spectral upsampling of both vertex maps together ([`crate::refine::zoomout_pair()`]) in the
    /// Laplace-Beltrami eigenbases solved for with the HKS's (one eigensolve per shape, `max(hks_eigenpairs,
    /// zoomout.k_end)` pairs); each source vertex then maps to a target vertex (barycentric weight 1), and
    /// likewise backwards. Measured in docs/registration.md sections 9, 10 and 17.
    #[default]
    Zoomout,
}

impl Default for MatchOptions {
    fn default() -> Self {
        let reg = RegistrationOptions::default();
        let al = AlignOptions::default();
        Self {
            grid: Grid::Cube,
            flow: FlowDevice::Auto,
            levels: reg.levels,
            alpha: 1.0,
            solves_per_level: reg.solves_per_level,
            hks_eigenpairs: 100,
            hks_times: vec![0.0625, 0.03, 0.015, 0.0075],
            align_channels: 3,
            bandwidth: al.bandwidth,
            max_candidates: al.max_candidates,
            half_turns: true,
            quarter_turns: false,
            half_turn_margin: 0.25,
            half_turn_coarse_margin: 0.15,
            alpha_per_level: Vec::new(),
            max_step: 3.0,
            symmetric: reg.symmetric,
            iterations: reg.iterations,
            channel_weights: Vec::new(),
            selection_levels: 2,
            channels: ChannelKind::default(),
            selection: SelectionCriterion::default(),
            selection_nudges: 4,
            selection_nudge_degrees: 1.0,
            selection_nudge_margin: 0.05,
            selection_tie_margin: 0.002,
            realign: 1,
            polish_gate: Some(0.5),
            polish_turns: vec![20.0, 10.0, 5.0],
            sphere_distortion: 0.1,
            landmark_weight: 0.0,
            landmark_distance: crate::landmarks::LANDMARK_DISTANCE,
            refinement: Refinement::default(),
            reregister_gate: Some(5.0),
            reregister_rounds: 3,
            reregister_curvature_rise: Some(0.005),
            reregister_hks_tolerance: 0.01,
            reregister_round_trip_hks_tolerance: Some(0.02),
            reregister_steps: vec![1.0, 0.5],
            reregister_fusion: Some(0.08),
            zoomout: ZoomOutOptions::default(),
            hks_descriptor_weight: 2.0,
            thorough_gate: Some(0.98),
            thorough_hks_descriptor_weight: 3.0,
            selection_zoomout: selection_zoomout_default(),
        }
    }
}

impl MatchOptions {
    /// Parses options from JSON (`{}` gives the defaults).
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for malformed JSON, unknown keys or bad values.
    pub fn from_json(json: &str) -> Result<Self> {
        let json = if json.trim().is_empty() { "{}" } else { json };
        let o: MatchOptions =
            serde_json::from_str(json).map_err(|e| Error::InvalidOption { name: "options", message: e.to_string() })?;
        o.check()?;
        Ok(o)
    }

    /// Checks value ranges.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] naming the first bad option.
    pub fn check(&self) -> Result<()> {
        let bad = |name, message: String| Err(Error::InvalidOption { name, message });
        if self.levels.is_empty() || self.levels.iter().any(|&n| !(4..=1024).contains(&n)) {
            return bad("levels", "need at least one level, each 4..=1024 pixels".into());
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return bad("alpha", format!("must be positive, got {}", self.alpha));
        }
        if self.solves_per_level == 0 || self.solves_per_level > 100 {
            return bad("solves_per_level", "must be 1..=100".into());
        }
        if self.hks_eigenpairs < 2 || self.hks_eigenpairs > 2000 {
            return bad("hks_eigenpairs", "must be 2..=2000".into());
        }
        if self.hks_times.is_empty() || self.hks_times.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return bad("hks_times", "need at least one positive time".into());
        }
        if !(self.hks_descriptor_weight.is_finite() && self.hks_descriptor_weight >= 0.0) {
            return bad("hks_descriptor_weight", format!("must be finite and >= 0, got {}", self.hks_descriptor_weight));
        }
        if !(self.thorough_hks_descriptor_weight.is_finite() && self.thorough_hks_descriptor_weight >= 0.0) {
            return bad("thorough_hks_descriptor_weight", format!("must be finite and >= 0, got {}", self.thorough_hks_descriptor_weight));
        }
        if self.thorough_gate.is_some_and(|g| !g.is_finite()) {
            return bad("thorough_gate", format!("must be finite, got {:?}", self.thorough_gate));
        }
        if self.align_channels == 0 {
            return bad("align_channels", "must be at least 1".into());
        }
        if self.max_candidates == 0 {
            return bad("max_candidates", "must be at least 1".into());
        }
        if !(self.half_turn_margin.is_finite() && self.half_turn_margin >= 0.0) {
            return bad("half_turn_margin", format!("must be finite and >= 0, got {}", self.half_turn_margin));
        }
        if !(self.half_turn_coarse_margin.is_finite() && self.half_turn_coarse_margin >= 0.0) {
            return bad("half_turn_coarse_margin", format!("must be finite and >= 0, got {}", self.half_turn_coarse_margin));
        }
        if !(self.selection_nudge_degrees > 0.0 && self.selection_nudge_degrees <= MAX_NUDGE_DEGREES) {
            return bad("selection_nudge_degrees", format!("must be in (0, {MAX_NUDGE_DEGREES}], got {}", self.selection_nudge_degrees));
        }
        if !(self.selection_nudge_margin.is_finite() && self.selection_nudge_margin >= 0.0) {
            return bad("selection_nudge_margin", format!("must be finite and >= 0, got {}", self.selection_nudge_margin));
        }
        if !(self.selection_tie_margin.is_finite() && self.selection_tie_margin >= 0.0) {
            return bad("selection_tie_margin", format!("must be finite and >= 0, got {}", self.selection_tie_margin));
        }
        if self.selection_nudges > MAX_SELECTION_NUDGES {
            return bad("selection_nudges", format!("must be at most {MAX_SELECTION_NUDGES}, got {}", self.selection_nudges));
        }
        if self.alpha_per_level.iter().any(|a| !(a.is_finite() && *a > 0.0)) {
            return bad("alpha_per_level", "every value must be positive".into());
        }
        if !(self.sphere_distortion.is_finite() && self.sphere_distortion >= 0.0) {
            return bad("sphere_distortion", format!("must be finite and >= 0, got {}", self.sphere_distortion));
        }
        if !(self.max_step.is_finite() && self.max_step > 0.0) {
            return bad("max_step", format!("must be positive, got {}", self.max_step));
        }
        if self.iterations == 0 || self.iterations > 10_000 {
            return bad("iterations", "must be 1..=10000".into());
        }
        if !(self.landmark_weight.is_finite() && self.landmark_weight >= 0.0) {
            return bad("landmark_weight", format!("must be finite and >= 0, got {}", self.landmark_weight));
        }
        if !(self.landmark_distance.is_finite() && self.landmark_distance > 0.0) {
            return bad("landmark_distance", format!("must be positive, got {}", self.landmark_distance));
        }
        self.zoomout.check()?;
        self.selection_zoomout.check()?;
        if self.reregister_gate.is_some_and(|g| !(g.is_finite() && g >= 0.0)) {
            return bad("reregister_gate", format!("must be finite and >= 0, got {:?}", self.reregister_gate));
        }
        if !(1..=MAX_REREGISTER_ROUNDS).contains(&self.reregister_rounds) {
            return bad("reregister_rounds", format!("must be 1 ..= {MAX_REREGISTER_ROUNDS}, got {}", self.reregister_rounds));
        }
        if self.reregister_curvature_rise.is_some_and(|r| !(r.is_finite() && r >= 0.0)) {
            return bad("reregister_curvature_rise", format!("must be finite and >= 0, got {:?}", self.reregister_curvature_rise));
        }
        if !(self.reregister_hks_tolerance.is_finite() && self.reregister_hks_tolerance >= 0.0) {
            return bad("reregister_hks_tolerance", format!("must be finite and >= 0, got {}", self.reregister_hks_tolerance));
        }
        if self.reregister_round_trip_hks_tolerance.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
            return bad("reregister_round_trip_hks_tolerance", format!("must be finite and >= 0, got {:?}", self.reregister_round_trip_hks_tolerance));
        }
        let steps = &self.reregister_steps;
        if !(1..=MAX_REREGISTER_STEPS).contains(&steps.len()) {
            return bad("reregister_steps", format!("must hold 1 ..= {MAX_REREGISTER_STEPS} fractions, got {}", steps.len()));
        }
        if let Some(s) = steps.iter().find(|&&s| !(s > 0.0 && s <= 1.0)) {
            return bad("reregister_steps", format!("every fraction must be in (0, 1], got {s}"));
        }
        if steps.iter().enumerate().any(|(i, s)| steps[..i].contains(s)) {
            return bad("reregister_steps", format!("fractions must be distinct, got {steps:?}"));
        }
        if self.reregister_fusion.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
            return bad("reregister_fusion", format!("must be finite and > 0, got {:?}", self.reregister_fusion));
        }
        if self.polish_gate.is_some_and(|g| !(g.is_finite() && g >= 0.0)) {
            return bad("polish_gate", format!("must be finite and >= 0, got {:?}", self.polish_gate));
        }
        if self.polish_turns.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return bad("polish_turns", format!("each turn must be finite and positive, got {:?}", self.polish_turns));
        }
        if self.zoomout.k_end > 2000 {
            return bad("zoomout", format!("k_end must be at most 2000 (eigenpairs to solve for), got {}", self.zoomout.k_end));
        }
        for row in &self.channel_weights {
            if row.len() != self.hks_times.len() || row.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || row.iter().all(|w| *w == 0.0) {
                return bad("channel_weights", "each row needs one non-negative weight per HKS time, not all zero".into());
            }
        }
        Ok(())
    }

    /// The sphere-map options of [`prepare`]: the defaults with the authalic stage run down to
    /// [`MatchOptions::sphere_distortion`].
    pub fn sphere_map_options(&self) -> SphereMapOptions {
        let mut o = SphereMapOptions::default();
        o.authalic_options.distortion_target = self.sphere_distortion;
        o
    }

    /// The optical-flow options these match options stand for (the other registration options at their
    /// defaults).
    pub fn registration_options(&self) -> RegistrationOptions {
        RegistrationOptions {
            grid: match self.grid {
                Grid::Cube => GridKind::Cube,
                Grid::Equirect => GridKind::Equirect,
            },
            levels: self.levels.clone(),
            alpha: if self.alpha_per_level.is_empty() { vec![self.alpha] } else { self.alpha_per_level.clone() },
            solves_per_level: self.solves_per_level,
            max_step: self.max_step,
            symmetric: self.symmetric,
            iterations: self.iterations,
            channel_weights: self.channel_weights.clone(),
            ..RegistrationOptions::default()
        }
    }
}

/// One registered rotation candidate.
#[derive(Debug, Clone, Serialize)]
pub struct CandidateReport {
    /// The candidate from the alignment.
    #[serde(flatten)]
    pub candidate: RotationCandidate,
    /// Rotation angle of the candidate in degrees.
    pub angle_degrees: f64,
    /// Symmetric residual after the selection levels ([`MatchOptions::selection_levels`]): mean squared
    /// normalised signal difference, both directions (smaller is better; see [`SelectionCriterion`]).
    pub selection_score: f64,
    /// Extremity mismatch after the selection levels
    /// ([`crate::candidate_selection::extremity_mismatch`], units of sqrt(area), smaller is better; `NaN`
    /// when a shape has no extremity).
    pub extremity_mismatch: f64,
    /// Geodesic distortion after the selection levels ([`crate::candidate_selection::geodesic_distortion`],
    /// units of sqrt(area), smaller is better; `NaN` unless [`SelectionCriterion::DistortionExtremities`]
    /// chose among several candidates).
    pub geodesic_distortion: f64,
    /// Geodesic distortion of the refined maps after the selection levels (units of sqrt(area), smaller is
    /// better; `NaN` unless [`SelectionCriterion::ExtremitiesOrRefinedDistortion`] chose among several
    /// candidates, or quarter turns were scored: [`MatchOptions::quarter_turns`]).
    pub refined_distortion: f64,
    /// Correlation of the smoothed mean curvature through the refined maps after the selection levels (in
    /// `[-1, 1]`, larger is better; `NaN` unless [`SelectionCriterion::RefinedCurvature`] chose among several
    /// candidates).
    pub curvature_correlation: f64,
    /// Mean of `curvature_correlation` and of the same score of each nudged copy
    /// ([`MatchOptions::selection_nudges`]); the selection ranks by it when it is set. `NaN` unless two or
    /// more candidates were close and this one among them.
    pub nudged_curvature_correlation: f64,
    /// Correlation of the smoothed mean curvature through the rigidly rotated sphere maps, before
    /// registration ([`crate::candidate_selection::rigid_signal_correlation`], in `[-1, 1]`; `NaN` unless
    /// half turns were offered: then set on the best alignment candidate and on each half turn kept).
    pub rigid_curvature_correlation: f64,
    /// Whether the candidate is a half turn of the best alignment candidate ([`MatchOptions::half_turns`]),
    /// not a peak of the alignment's correlation.
    pub half_turn: bool,
    /// Whether the candidate is a quarter turn of the best alignment candidate
    /// ([`MatchOptions::quarter_turns`]); it passes the same gates as the half turns, and the fields that
    /// speak of half turns apply to it too.
    pub quarter_turn: bool,
    /// Correlation of the smoothed mean curvature through the nearest-vertex maps of the spheres after the
    /// selection levels (in `[-1, 1]`; `NaN` unless half turns were registered and the selection is
    /// [`SelectionCriterion::RefinedCurvature`]): the second gate, [`MatchOptions::half_turn_coarse_margin`].
    pub coarse_curvature_correlation: f64,
    /// Whether the second gate left this half turn out of the selection after the coarse levels.
    pub left_after_coarse_levels: bool,
    /// One-sided residual (source against target) where this candidate's registration stopped (smaller is
    /// better).
    pub residual: f64,
    /// Inverted triangles of the source and target spheres where this candidate's registration stopped.
    pub inverted: (usize, usize),
    /// Whether this candidate was registered through every level (only the kept one, unless every candidate
    /// runs every level).
    pub finished: bool,
}

/// How close the maps are to a bijection.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Bijectivity {
    /// Fraction of target vertices that are the nearest vertex of some source vertex.
    pub target_vertices_hit: f64,
    /// Fraction of source vertices that are the nearest vertex of some target vertex.
    pub source_vertices_hit: f64,
    /// Mean round-trip error source -> target -> source by nearest vertices, Euclidean on the source, in units
    /// of sqrt(source area).
    pub round_trip_mean: f64,
    /// Largest round-trip error, same units.
    pub round_trip_max: f64,
}

/// Everything a run measured and decided, for reports (`report.json`, the page).
#[derive(Debug, Clone, Serialize)]
pub struct MatchReport {
    /// The options used.
    pub options: MatchOptions,
    /// Vertex and face counts of source and target.
    pub sizes: [(usize, usize); 2],
    /// Wall-clock seconds per stage, in order.
    pub stage_seconds: Vec<(String, f64)>,
    /// Sphere-map diagnostics of source and target.
    pub sphere: [SphereDiagnostics; 2],
    /// Every registered candidate, in alignment order (best correlation first).
    pub candidates: Vec<CandidateReport>,
    /// Half turns ([`MatchOptions::half_turns`]) dropped by the gate [`MatchOptions::half_turn_margin`]
    /// before registration (0 when off).
    pub half_turns_dropped: usize,
    /// Whether the selection's curvature score preferred a quarter turn ([`MatchOptions::quarter_turns`])
    /// that the refined maps' geodesic distortion did not witness, so the best of the other candidates was
    /// kept instead.
    pub quarter_turn_refused: bool,
    /// Whether two or more close candidates' nudged means tied ([`MatchOptions::selection_tie_margin`]) and
    /// the extremity mismatch chose among them.
    pub selection_tie: bool,
    /// Index into `candidates` of the one kept.
    pub chosen: usize,
    /// The kept rotation (row-major), mapping the source sphere onto the target sphere: the chosen
    /// candidate's, corrected by [`MatchOptions::realign`] and polished ([`MatchOptions::polish_gate`]) when
    /// on, or the refined maps' rotation when the re-registration's maps were kept
    /// ([`MatchOptions::reregister_gate`]).
    pub rotation: [[f64; 3]; 3],
    /// Angle of the [`MatchOptions::realign`] corrections together, degrees (0 when off).
    pub realign_degrees: f64,
    /// The rotation polish ([`MatchOptions::polish_gate`]): `None` when off or not possible.
    pub polish: Option<PolishReport>,
    /// The re-registrations from the refined maps ([`MatchOptions::reregister_gate`]), one per round looked
    /// at, in order: every one but the last was kept; empty when off.
    pub reregistration: Vec<ReregistrationReport>,
    /// The agreement of the returned maps ([`MapAgreement`]; `None` without the `zoomout` refinement or
    /// its descriptor term, whose curvatures it needs).
    pub agreement: Option<MapAgreement>,
    /// The thorough refinement ([`MatchOptions::thorough_gate`]): `None` when off or over its gate.
    pub thorough: Option<ThoroughReport>,
    /// Landmark pairs `(source vertex, target vertex)` whose geodesic distances were added as channels
    /// ([`MatchOptions::landmark_weight`]; empty when off or when no extremities matched).
    pub landmarks: Vec<(usize, usize)>,
    /// Extremities found on the source and on the target ([`crate::candidate_selection::signal_extremities`]
    /// of the finest HKS channel; `None` when not looked for: one candidate and no landmarks).
    pub extremity_counts: Option<(usize, usize)>,
    /// Fractions of source and of target vertices whose nearest vertex the refinement changed
    /// ([`MatchOptions::refinement`]; 0 when off).
    pub refinement_changed: (f64, f64),
    /// Map quality figures (of the returned maps, after the refinement).
    pub bijectivity: Bijectivity,
    /// Where the flow ran: "gpu" when every solve of the run ran on the GPU, else "cpu" (also after a
    /// fallback mid-run; see `flow_notices`).
    pub flow_device: String,
    /// Name of the GPU adapter found, whether it was used or not (`None`: no adapter was looked for or
    /// found).
    pub flow_adapter: Option<String>,
    /// One-line notices about the flow device: why `auto` chose the CPU, or that the GPU failed and the run
    /// finished on the CPU kernel (and why).
    pub flow_notices: Vec<String>,
    /// Flow solves run on the GPU and on the CPU, in that order.
    pub flow_solves: (usize, usize),
}

/// What the rotation polish did ([`MatchOptions::polish_gate`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PolishReport {
    /// Symmetric residual of the kept rotation's coarse registration (normalised channels, squared units).
    pub residual_before: f64,
    /// The same for the polished rotation (equal to `residual_before` when no turn lowered it).
    pub residual_after: f64,
    /// When a turn lowered the coarse residual: the symmetric residuals at the finest level of the kept and
    /// of the polished rotation's full registrations, in that order. The polished rotation is taken only
    /// when its residual is the smaller one.
    pub fine_residuals: Option<(f64, f64)>,
    /// Angle between the rotation the registration ends with and the kept one, degrees (0 when the gate was
    /// not passed, no turn lowered the coarse residual or the finest level kept the rotation).
    pub degrees: f64,
    /// Coarse registrations run for the polish, the one that measured the kept rotation's residual
    /// included.
    pub trials: usize,
}

/// What the thorough refinement did ([`MatchOptions::thorough_gate`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ThoroughReport {
    /// The agreement of the maps it started from (the refinement's, or the re-registration's).
    pub before: MapAgreement,
    /// The agreement of its own maps.
    pub after: MapAgreement,
    /// Whether its maps were kept (higher HKS agreement, curvature agreement not lower).
    pub kept: bool,
}

/// What the re-registration from the refined maps did ([`MatchOptions::reregister_gate`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ReregistrationReport {
    /// Angle between the rotation that best explains the refined maps and the kept rotation, degrees.
    pub degrees: f64,
    /// Mean round trip of the first maps and, when the gate was passed, of the re-registered ones
    /// ([`Bijectivity::round_trip_mean`], units of sqrt(source area)): those of the kept start, or of the
    /// first start when none was kept.
    pub round_trips: (f64, Option<f64>),
    /// Agreement of the shapes' signals through the first and the re-registered maps, when the gate was
    /// passed ([`MatchOptions::reregister_curvature_rise`]): of the same start as `round_trips`.
    pub agreements: Option<(MapAgreement, MapAgreement)>,
    /// Whether the re-registered maps were kept.
    pub kept: bool,
    /// Every start of the round, in the order of [`MatchOptions::reregister_steps`] (empty under the gate).
    pub trials: Vec<ReregistrationTrial>,
}

impl ReregistrationReport {
    /// The start `round_trips` and `agreements` describe: the kept one, or the first when none was kept
    /// (`None` under the gate).
    pub fn reported_trial(&self) -> Option<&ReregistrationTrial> {
        self.trials.iter().find(|t| t.kept).or(self.trials.first())
    }
}

/// One start of a re-registration round ([`MatchOptions::reregister_steps`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ReregistrationTrial {
    /// Fraction of the way from the kept rotation to the implied one that the registration started from.
    pub step: f64,
    /// Mean round trip of its refined maps ([`Bijectivity::round_trip_mean`], units of sqrt(source area)).
    pub round_trip: f64,
    /// Agreement of the shapes' signals through its refined maps.
    pub agreement: MapAgreement,
    /// Whether it passed the keep test against the round's first maps ([`MatchOptions::reregister_gate`]).
    pub passes: bool,
    /// Whether its maps were kept: it passed, with the highest curvature agreement of those that did.
    pub kept: bool,
    /// With [`MatchOptions::reregister_fusion`], for a start whose own maps failed the keep test: the
    /// patches where its maps and the round's first maps disagree, and of those the patches taken from the
    /// first maps, summed over both directions. When some were taken, the start's round trip, agreement and
    /// test are those of the fused maps. `None`: no fusion (off, or the start's own maps passed).
    #[serde(default)]
    pub fused_patches: Option<(usize, usize)>,
}

/// How well the shapes' signals agree through a pair of vertex maps: the correlation between each vertex's
/// value and the value at the vertex it maps to ([`signal_correlation`]), the mean of the forward and the
/// backward map. In `[-1, 1]`, `NaN` when a signal is constant.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct MapAgreement {
    /// Of the smoothed signed mean curvature ([`crate::operators::smoothed_mean_curvature`] at
    /// [`CURVATURE_SMOOTHING`]).
    pub curvature: f64,
    /// Of the HKS registration channels ([`PreparedShape::channels`]), averaged over the channels.
    pub hks: f64,
}

impl MapAgreement {
    /// The agreement of `curvatures` (source's, target's; #Vs and #Vt) and of both shapes' channels through
    /// `forward` (#Vs target vertices) and `backward` (#Vt source vertices).
    fn of(forward: &[usize], backward: &[usize], curvatures: (&[f64], &[f64]), src: &PreparedShape, tgt: &PreparedShape) -> Self {
        let both = |s: &[f64], t: &[f64]| 0.5 * (signal_correlation(s, t, forward) + signal_correlation(t, s, backward));
        let n = src.channels.len().min(tgt.channels.len());
        let hks = src.channels.iter().zip(&tgt.channels).map(|(s, t)| both(s, t)).sum::<f64>() / n as f64;
        MapAgreement { curvature: both(curvatures.0, curvatures.1), hks }
    }

    /// Whether maps with agreement `self` replace maps with `old` whose round trip is not longer than
    /// theirs: the curvature agreement rose by more than `rise` and the HKS agreement fell by no more than
    /// `hks_tolerance` (false when either is `NaN`).
    fn clearly_better_than(&self, old: &MapAgreement, rise: f64, hks_tolerance: f64) -> bool {
        self.curvature - old.curvature > rise && self.hks - old.hks >= -hks_tolerance
    }
}

/// The keep test of a re-registered start ([`MatchOptions::reregister_gate`]): whether maps with mean round
/// trip `after.0` and agreement `after.1` replace the round's first maps (`before`). They do when their round
/// trip is shorter and their HKS agreement fell by no more than
/// [`MatchOptions::reregister_round_trip_hks_tolerance`] (an HKS agreement that is `NaN`, a constant
/// channel, leaves the round trip to decide), or when the curvature agrees clearly better
/// ([`MatchOptions::reregister_curvature_rise`], [`MatchOptions::reregister_hks_tolerance`]).
fn passes_keep_test(options: &MatchOptions, before: (f64, &MapAgreement), after: (f64, &MapAgreement)) -> bool {
    let ((rt_old, old), (rt_new, new)) = (before, after);
    let agrees = options.reregister_curvature_rise.is_some_and(|rise| new.clearly_better_than(old, rise, options.reregister_hks_tolerance));
    let hks_fell = |tolerance: f64| new.hks - old.hks < -tolerance;
    let shorter = rt_new < rt_old && !options.reregister_round_trip_hks_tolerance.is_some_and(hks_fell);
    shorter || agrees
}

/// The result of [`run`]: dense maps both ways.
#[derive(Debug, Clone)]
pub struct MatchResult {
    /// For each source vertex (#Vs), its corresponding point on the target (target face + barycentric).
    pub forward: Vec<SurfacePoint>,
    /// For each source vertex, the nearest target vertex on the registered spheres.
    pub forward_vertices: Vec<usize>,
    /// For each target vertex (#Vt), its point on the source.
    pub backward: Vec<SurfacePoint>,
    /// For each target vertex, the nearest source vertex.
    pub backward_vertices: Vec<usize>,
    /// Registered source sphere (#Vs unit vectors).
    pub source_sphere: Vec<Vec3>,
    /// Registered target sphere (#Vt unit vectors).
    pub target_sphere: Vec<Vec3>,
    /// Source sphere-map positions (#Vs) after the chosen rotation and before the flow, in the frame of the
    /// registration grid: the border-vertex figures are taken on these.
    pub source_sphere_initial: Vec<Vec3>,
    /// Target sphere-map positions (#Vt) before the flow, in the frame of the registration grid (the target
    /// is not rotated): the seed's border vertices are taken on these
    /// ([`crate::eval::border_sources_on_target`]).
    pub target_sphere_initial: Vec<Vec3>,
    /// What happened.
    pub report: MatchReport,
}

/// How [`match_prepared`] chooses between rotation candidates, after registering each on the coarse
/// selection levels ([`MatchOptions::selection_levels`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SelectionCriterion {
    /// The largest correlation of the smoothed signed mean curvature through the refined maps
    /// ([`crate::candidate_selection::signal_correlation`] of
    /// [`crate::operators::smoothed_mean_curvature`] at [`crate::operators::CURVATURE_SMOOTHING`], source
    /// vertex against its image). The refined maps are the nearest-vertex maps of each candidate's
    /// registration after the selection levels, refined by the pipeline's ZoomOut ([`MatchOptions::zoomout`],
    /// both directions together). Without a finite correlation, as
    /// [`SelectionCriterion::ExtremitiesOrRefinedDistortion`] without distortions (the extremities). Default
    /// (docs/registration.md section 14).
    #[default]
    RefinedCurvature,
    /// [`SelectionCriterion::Extremities`], unless the geodesic distortion of the refined maps is decisive
    /// (the second smallest more than [`DECISIVE_DISTORTION_RATIO`] times the smallest) or the extremities
    /// are too few to tell (a shape with fewer than [`MIN_DECIDING_EXTREMITIES`]): then the candidate with
    /// the smallest refined distortion. The refined maps are the nearest-vertex maps of each candidate's registration after
    /// the selection levels, refined by the pipeline's ZoomOut ([`MatchOptions::zoomout`], both directions
    /// together), and their distortion is [`crate::candidate_selection::vertex_map_distortion`]
    /// (docs/registration.md sections 11, 12; the default before section 14).
    ExtremitiesOrRefinedDistortion,
    /// The smallest extremity mismatch ([`crate::candidate_selection::extremity_mismatch`]: how far the mapped
    /// extremities of the finest HKS channel land from the other shape's, in units of sqrt(area)); candidates
    /// within [`SELECTION_TIE`] of the best are decided by the residual. On TOSCA humans the residual alone
    /// picks the half turn front-to-back (docs/registration.md section 6).
    Extremities,
    /// The smallest symmetric signal residual (the base method's choice).
    Residual,
    /// The smallest sum of the geodesic distortion ([`crate::candidate_selection::geodesic_distortion`],
    /// over [`crate::candidate_selection::DISTORTION_SAMPLES`] farthest-point samples of the source) and the
    /// extremity mismatch, each divided by its best value over the candidates; without finite mismatches the
    /// distortion alone.
    DistortionExtremities,
}

/// Under [`SelectionCriterion::ExtremitiesOrRefinedDistortion`], the refined maps' geodesic distortion
/// decides when the second smallest exceeds the smallest by this factor (dimensionless). 2.0
/// (docs/registration.md section 11): on 49 TOSCA and Sumner multi-candidate pairs a gate at 1.2 fixed 8
/// wrong picks and kept every right one, but in the full TOSCA run it broke 3 other pairs, whose ratios
/// were 1.29, 1.30 and 1.60; the wrong picks it fixed at ratios above 2 (2.30, 3.97, 6.09) stay fixed.
pub const DECISIVE_DISTORTION_RATIO: Real = 2.0;

/// Under [`SelectionCriterion::ExtremitiesOrRefinedDistortion`], the extremity mismatch decides only when
/// both shapes have at least this many extremities ([`crate::candidate_selection::signal_extremities`] of
/// the finest HKS channel); otherwise the smallest refined distortion does. 3 (docs/registration.md section
/// 12): a body shows 4-6 (head, hands or paws, feet, tail); with 1 or 2 (a curled-up pose, arms along the
/// body) the mismatch of a wrong rotation can be the smaller. 9 of the 93 development shapes have at most 2;
/// on the 37 multi-candidate pairs of the full benchmarks that involve one, the extremities chose wrong 8
/// times and the refined distortion twice (each wrong choice a mean NGE more than 0.02 above the best
/// candidate's), once on the same pair.
pub const MIN_DECIDING_EXTREMITIES: usize = 3;

/// Extremity mismatches closer than this (units of sqrt(area)) count as a tie under
/// [`SelectionCriterion::Extremities`], decided by the residual.
pub const SELECTION_TIE: Real = 0.005;

/// How the per-vertex registration channels are made from the heat kernel signature
/// `h(x, t) = sum_i exp(-lambda_i t) phi_i(x)^2` (unit-area shape, `lambda_0 = 0`, `phi_0 = 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ChannelKind {
    /// `log h(x, t)` with every term, `lambda_0` included (default). At coarse times this is
    /// `log(1 + e(x))` with `e` small, i.e. nearly the linear HKS; at fine times the log evens out the
    /// curvature peaks.
    #[default]
    LogHks,
    /// `h(x, t)` itself (the constant `lambda_0` term only shifts it; channels are normalised downstream).
    Hks,
    /// `log(sum_{i>=1} exp(-lambda_i t) phi_i(x)^2)`: the constant term left out before the log (the first
    /// version). Measured unstable between poses at coarse times, where it is `log phi_1(x)^2` and blows up
    /// near the nodal set of `phi_1`.
    LogNoConstant,
}

/// [`hks_channels_with`] with the default [`ChannelKind::LogHks`].
pub fn hks_channels(solver: &HksSolver, times: &[f64]) -> Vec<Vec<f64>> {
    hks_channels_with(solver, times, ChannelKind::default())
}

/// Per-vertex registration channels from HKS eigenpairs, one per time in `times` (each #V values), made
/// as `kind` says. The eigenpairs must be those of the unit-area shape (as [`HksSolver::new`] computes
/// them), `phi_i` M-orthonormal.
pub fn hks_channels_with(solver: &HksSolver, times: &[f64], kind: ChannelKind) -> Vec<Vec<f64>> {
    channels_of_first(solver.eigenpairs(), solver.eigenpairs().len(), times, kind)
}

/// [`hks_channels_with`] from the first `count` of `pairs` only.
fn channels_of_first(pairs: &EigenPairs, count: usize, times: &[f64], kind: ChannelKind) -> Vec<Vec<f64>> {
    let n = pairs.n;
    let count = count.min(pairs.len());
    let first = if kind == ChannelKind::LogNoConstant { 1 } else { 0 };
    times
        .iter()
        .map(|&t| {
            let mut h = vec![0.0; n];
            // exp(-(lambda_i - lambda_first) t): the common factor exp(-lambda_first t) only shifts the log
            // (or scales the linear HKS of both shapes alike up to their spectra) and would underflow.
            let l0 = if first < count { pairs.values[first].max(0.0) } else { 0.0 };
            for i in first..count {
                let w = (-(pairs.values[i].max(0.0) - l0) * t).exp();
                if w < 1e-30 {
                    break;
                }
                for (hv, p) in h.iter_mut().zip(pairs.vector(i)) {
                    *hv += w * p * p;
                }
            }
            if kind == ChannelKind::Hks {
                if l0 > 0.0 {
                    let s = (-l0 * t).exp();
                    h.iter_mut().for_each(|v| *v *= s);
                }
                return h;
            }
            let floor = h.iter().cloned().fold(0.0, Real::max) * 1e-12 + 1e-300;
            h.iter().map(|v| (v + floor).ln()).collect()
        })
        .collect()
}

/// Progress stage name of the map refinement ([`Refinement::Zoomout`]).
pub const STAGE_REFINEMENT: &str = "spectral refinement";

/// Progress stage name of the geodesic distortion scores of the rotation candidates (only with several
/// candidates under [`SelectionCriterion::ExtremitiesOrRefinedDistortion`] or
/// [`SelectionCriterion::DistortionExtremities`]).
pub const STAGE_SELECTION: &str = "candidate selection";

/// Progress stage name of the nudged scores of close rotation candidates ([`MatchOptions::selection_nudges`];
/// only when two or more are close): the fraction of the nudged copies registered and scored.
pub const STAGE_NUDGES: &str = "candidate nudges";

/// Largest [`MatchOptions::selection_nudge_degrees`]: a nudge is a small turn, not another candidate.
pub const MAX_NUDGE_DEGREES: f64 = 30.0;

/// Most [`MatchOptions::selection_nudges`] per candidate.
pub const MAX_SELECTION_NUDGES: usize = 32;

/// `n` rotations by `degrees` about axes evenly spread over the sphere (a Fibonacci spiral of `n` points,
/// fixed, so the nudges are deterministic): the nudges of [`MatchOptions::selection_nudges`].
pub fn nudge_rotations(n: usize, degrees: f64) -> Vec<Mat3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f64;
            Mat3::from_axis_angle(Vec3::new(r * a.cos(), r * a.sin(), z), degrees.to_radians())
        })
        .collect()
}

/// Progress stage name of the rotation polish ([`MatchOptions::polish_gate`]; only above its gate): the
/// fraction of its coarse trial registrations run, then of the check at the finest level.
pub const STAGE_POLISH: &str = "rotation polish";

/// Progress stage name of the re-registration from the refined maps ([`MatchOptions::reregister_gate`];
/// only above its gate): in round `k` (from 0) of at most `n` ([`MatchOptions::reregister_rounds`]), `k / n`
/// while the registration runs again and `(k + 0.5) / n` while its maps are refined; 1 when the rounds end.
pub const STAGE_REREGISTRATION: &str = "re-registration";

/// Progress stage name of the thorough refinement ([`MatchOptions::thorough_gate`]; only under its gate):
/// the fraction of its rounds.
pub const STAGE_THOROUGH: &str = "thorough refinement";

/// Most re-registrations one match may run ([`MatchOptions::reregister_rounds`]).
pub const MAX_REREGISTER_ROUNDS: usize = 5;

/// Most starts of one re-registration round ([`MatchOptions::reregister_steps`]).
pub const MAX_REREGISTER_STEPS: usize = 4;

/// A progress callback mapping a sub-task's fraction `f` to `offset + width * f` of `progress`.
fn progress_scaled<'p>(progress: &'p Progress<'p>, offset: f64, width: f64) -> impl Fn(&str, f64) -> bool + 'p {
    move |stage: &str, f: f64| progress.report(stage, offset + width * f).is_ok()
}

/// The rotation a fraction `t` of the way from `a` to `b` on the shortest great arc between them (slerp
/// of unit quaternions; `t = 0` gives `a`, `t = 1` gives `b`).
fn slerp_rotation(a: Mat3, b: Mat3, t: f64) -> Mat3 {
    let (qa, qb) = (glam::DQuat::from_mat3(&a).normalize(), glam::DQuat::from_mat3(&b).normalize());
    Mat3::from_quat(qa.slerp(qb, t).normalize())
}

fn rotate(positions: &[Vec3], r: Mat3) -> Vec<Vec3> {
    positions.iter().map(|p| (r * *p).normalize()).collect()
}

fn nearest_maps(from: &[Vec3], onto: &MeshLocator) -> (Vec<SurfacePoint>, Vec<usize>) {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        from.par_iter().map(|p| (onto.nearest_point(*p), onto.nearest_vertex(*p))).unzip()
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    {
        from.iter().map(|p| (onto.nearest_point(*p), onto.nearest_vertex(*p))).unzip()
    }
}

/// Dense maps both ways between two meshes: for each source vertex a point and a vertex of the target, and
/// the other way round.
struct PairMaps {
    forward: Vec<SurfacePoint>,
    forward_vertices: Vec<usize>,
    backward: Vec<SurfacePoint>,
    backward_vertices: Vec<usize>,
    /// Fractions of source and of target vertices whose vertex the refinement changed ((0, 0) unrefined).
    changed: (f64, f64),
}

/// The maps of a finished registration: every vertex to the nearest point (and vertex) of the other
/// registered sphere, reported as stage `maps`.
fn nearest_pair_maps(reg: &optical_flow::Registration, source: &TriMesh, target: &TriMesh, progress: &Progress) -> Result<PairMaps> {
    progress.report("maps", 0.0)?;
    let tgt_locator = MeshLocator::try_new(&reg.tgt_positions, &target.faces)?;
    let (forward, forward_vertices) = nearest_maps(&reg.src_positions, &tgt_locator);
    progress.report("maps", 0.5)?;
    let src_locator = MeshLocator::try_new(&reg.src_positions, &source.faces)?;
    let (backward, backward_vertices) = nearest_maps(&reg.tgt_positions, &src_locator);
    progress.report("maps", 1.0)?;
    Ok(PairMaps { forward, forward_vertices, backward, backward_vertices, changed: (0.0, 0.0) })
}

/// `maps` from `source` to `target` refined by ZoomOut ([`refine::zoomout_pair`]) in the shapes' spectral
/// `bases` (source, target), anchored on the registered spheres of `reg`, with the descriptor term of
/// `descriptors` (source's, target's, columns; [`refinement_descriptors`]) when given; vertex maps, so each point is
/// its vertex.
#[allow(clippy::too_many_arguments)]
fn refined_pair_maps(
    maps: &PairMaps,
    reg: &optical_flow::Registration,
    source: &TriMesh,
    target: &TriMesh,
    bases: &(SpectralBasis, SpectralBasis),
    descriptors: Option<&(Vec<f64>, Vec<f64>, usize)>,
    zoomout: &ZoomOutOptions,
    progress: &Progress,
    stage: &str,
) -> Result<PairMaps> {
    let anchors = Anchors { source: &reg.src_positions, target: &reg.tgt_positions };
    let descriptors = descriptors.map(|(s, t, dims)| Descriptors { source: s, target: t, dims: *dims, capped: 1 });
    let (fwd, bwd) = refine::zoomout_pair(
        &bases.0,
        &bases.1,
        &maps.forward_vertices,
        &maps.backward_vertices,
        Some(anchors),
        descriptors,
        zoomout,
        progress,
        stage,
    )?;
    Ok(PairMaps {
        forward: refine::vertex_points(&fwd.vertices, target),
        forward_vertices: fwd.vertices,
        backward: refine::vertex_points(&bwd.vertices, source),
        backward_vertices: bwd.vertices,
        changed: (fwd.changed, bwd.changed),
    })
}

/// One column of the refinement's descriptors ([`ZoomOutOptions::descriptor_weight`]) from a signal on both
/// shapes (#Vs and #Vt values): standardised over both shapes together (one mean and one standard
/// deviation over all #Vs + #Vt vertices, each vertex counted once), clamped to +-[`DESCRIPTOR_CLAMP`]
/// standard deviations, so that a few sharp tips do not outweigh the rest, then times `scale`.
fn descriptor_column(source: &[f64], target: &[f64], scale: f64) -> (Vec<f64>, Vec<f64>) {
    let (mean, variance) = crate::math::joint_mean_variance(source, target);
    let spread = variance.sqrt().max(f64::MIN_POSITIVE);
    let standardised = |v: &[f64]| v.iter().map(|x| ((x - mean) / spread).clamp(-DESCRIPTOR_CLAMP, DESCRIPTOR_CLAMP) * scale).collect();
    (standardised(source), standardised(target))
}

/// The refinement's descriptors: first the [`descriptor_column`] of the smoothed mean curvatures `(hs,
/// ht)` ([`smoothed_mean_curvature`] at [`CURVATURE_SMOOTHING`] of the unit-area copies, units of
/// 1/sqrt(area), so the column does not change with the inputs' scale; the one capped column), then, with
/// `hks_weight > 0`, the column of each HKS channel (`cs`, `ct`: the shapes' channels, each #V) times
/// `hks_weight`. Returns `(source, target, dims)`, row-major `#V x dims`.
fn refinement_descriptors(hs: &[f64], ht: &[f64], cs: &[Vec<f64>], ct: &[Vec<f64>], hks_weight: f64) -> (Vec<f64>, Vec<f64>, usize) {
    let mut columns = vec![descriptor_column(hs, ht, 1.0)];
    if hks_weight > 0.0 {
        columns.extend(cs.iter().zip(ct).map(|(a, b)| descriptor_column(a, b, hks_weight)));
    }
    let dims = columns.len();
    let source = (0..hs.len()).flat_map(|i| columns.iter().map(move |c| c.0[i])).collect();
    let target = (0..ht.len()).flat_map(|i| columns.iter().map(move |c| c.1[i])).collect();
    (source, target, dims)
}

/// Where [`descriptor_column`] clamps a standardised signal, in standard deviations.
const DESCRIPTOR_CLAMP: f64 = 3.0;

/// A mesh's vertex positions scaled to unit total area ([`TriMesh::unit_area_normalization`]'s
/// scale; not centred, as only distances are taken from them): length n, unit sqrt(area).
fn unit_area_positions(mesh: &TriMesh) -> Vec<Vec3> {
    let scale = mesh.unit_area_normalization().scale;
    mesh.positions.iter().map(|&p| p * scale).collect()
}

/// `second` fused with `first` in both directions ([`MatchOptions::reregister_fusion`],
/// [`refine::fuse_vertex_maps`]); `unit` holds the source's and the target's positions at unit area
/// ([`unit_area_positions`]). Returns the fused maps and [`ReregistrationTrial::fused_patches`]. The
/// surface points follow the fused vertex maps.
fn fused_pair_maps(first: &PairMaps, second: &PairMaps, source: &TriMesh, target: &TriMesh, unit: &(Vec<Vec3>, Vec<Vec3>), bases: &(SpectralBasis, SpectralBasis), threshold: f64) -> (PairMaps, (usize, usize)) {
    let (xs, xt) = unit;
    let (fwd, bwd) = crate::parallel::both(
        || refine::fuse_vertex_maps(&first.forward_vertices, &second.forward_vertices, xs, xt, &bases.0.neighbours, threshold),
        || refine::fuse_vertex_maps(&first.backward_vertices, &second.backward_vertices, xt, xs, &bases.1.neighbours, threshold),
    );
    let patches = (fwd.patches + bwd.patches, fwd.from_first + bwd.from_first);
    let maps = PairMaps {
        forward: refine::vertex_points(&fwd.vertices, target),
        forward_vertices: fwd.vertices,
        backward: refine::vertex_points(&bwd.vertices, source),
        backward_vertices: bwd.vertices,
        changed: second.changed,
    };
    (maps, patches)
}

fn bijectivity(source: &TriMesh, forward_vertices: &[usize], backward_vertices: &[usize], nt: usize) -> Bijectivity {
    let ns = source.vertex_count();
    let mut hit_t = vec![false; nt];
    forward_vertices.iter().for_each(|&t| hit_t[t] = true);
    let mut hit_s = vec![false; ns];
    backward_vertices.iter().for_each(|&s| hit_s[s] = true);
    let scale = 1.0 / source.area().sqrt();
    let (mut sum, mut max) = (0.0, 0.0f64);
    for (v, &t) in forward_vertices.iter().enumerate() {
        let back = backward_vertices[t];
        let e = (source.positions[v] - source.positions[back]).length() * scale;
        sum += e;
        max = max.max(e);
    }
    Bijectivity {
        target_vertices_hit: hit_t.iter().filter(|h| **h).count() as f64 / nt as f64,
        source_vertices_hit: hit_s.iter().filter(|h| **h).count() as f64 / ns as f64,
        round_trip_mean: sum / ns as f64,
        round_trip_max: max,
    }
}

fn rows(m: Mat3) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|k| m.col(k)[i]))
}

/// One mesh made ready for matching: validated, mapped to the sphere, with its HKS channels. Preparing a
/// template once and matching it against many shapes saves its sphere map and eigensolve.
#[derive(Debug, Clone)]
pub struct PreparedShape {
    /// The mesh.
    pub mesh: TriMesh,
    /// Sphere-map positions (#V unit vectors).
    pub sphere: Vec<Vec3>,
    /// Sphere-map diagnostics.
    pub sphere_diagnostics: SphereDiagnostics,
    /// Registration channels ([`hks_channels`]), one per HKS time, each #V.
    pub channels: Vec<Vec<f64>>,
    /// The Laplace-Beltrami eigenpairs of the unit-area copy of the mesh (consistent mass,
    /// `max(hks_eigenpairs, zoomout.k_end)` of them under [`Refinement::Zoomout`], else `hks_eigenpairs`): the
    /// first [`MatchOptions::hks_eigenpairs`] make the channels, all of them the basis of the refinement.
    pub eigenpairs: EigenPairs,
    /// Seconds spent: (sphere map, HKS).
    pub seconds: (f64, f64),
}

/// Validates `mesh`, maps it to the sphere and computes its HKS channels with `options`.
///
/// # Errors
/// The validation error, numerical failures, [`Error::Cancelled`].
pub fn prepare(mesh: &TriMesh, options: &MatchOptions, progress: &Progress) -> Result<PreparedShape> {
    options.check()?;
    validate(mesh)?;
    let mut timer = StageTimer::start();
    let sphere = sphere_map(mesh, &options.sphere_map_options(), progress)?;
    timer.mark("sphere");
    let eigenpairs = match options.refinement {
        Refinement::Zoomout => options.hks_eigenpairs.max(options.zoomout.k_end),
        Refinement::None => options.hks_eigenpairs,
    };
    let hks_opts = HksOptions { k: eigenpairs, times: options.hks_times.clone(), ..HksOptions::default() };
    let solver = HksSolver::new(mesh, &hks_opts, progress)?;
    // the channels from the first hks_eigenpairs only, whatever the refinement solved for
    let channels = channels_of_first(solver.eigenpairs(), options.hks_eigenpairs, &options.hks_times, options.channels);
    let all = solver.into_eigenpairs();
    timer.mark("hks");
    Ok(PreparedShape {
        mesh: mesh.clone(),
        sphere: sphere.positions,
        sphere_diagnostics: sphere.diagnostics,
        channels,
        eigenpairs: all,
        seconds: (timer.stages[0].1, timer.stages[1].1),
    })
}

/// Largest combined vertex count of two meshes that [`prepare_pair`] prepares at the same time (natively):
/// each eigensolve holds its Krylov basis (`max(2k + 20, k + 40)` vectors of #V doubles, about 190 MiB
/// for 200 eigenpairs of a 60 000-vertex mesh) and a sparse factorisation, so larger pairs are prepared one after
/// the other to bound the peak memory.
pub const PARALLEL_PREPARE_MAX_VERTICES: usize = 200_000;

/// [`prepare`] of both shapes. Natively (feature `parallel`), when the two meshes have at most
/// [`PARALLEL_PREPARE_MAX_VERTICES`] vertices together, the target is prepared on a second thread while
/// this one prepares the source (each preparation is deterministic on its own, so the results are those of
/// two [`prepare`] calls); `progress` then hears the source's stages, and cancelling it stops both.
/// Otherwise, and on wasm32, one after the other.
///
/// # Errors
/// As [`prepare`]: the first shape that fails (when the target fails, the source stops and the target's
/// error is returned).
pub fn prepare_pair(source: &TriMesh, target: &TriMesh, options: &MatchOptions, progress: &Progress) -> Result<(PreparedShape, PreparedShape)> {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    if source.vertex_count() + target.vertex_count() <= PARALLEL_PREPARE_MAX_VERTICES {
        use std::sync::atomic::{AtomicBool, Ordering};
        // `stop_target`: the source failed or was cancelled; `target_failed`: stop the source, the target's
        // error is the answer
        let (stop_target, target_failed) = (AtomicBool::new(false), AtomicBool::new(false));
        return std::thread::scope(|scope| {
            let target_job = scope.spawn(|| {
                let keep_going = |_: &str, _: f64| !stop_target.load(Ordering::Relaxed);
                let tgt = prepare(target, options, &Progress::new(&keep_going));
                if tgt.is_err() {
                    target_failed.store(true, Ordering::Relaxed);
                }
                tgt
            });
            let watch = |stage: &str, fraction: f64| {
                let keep_going = !target_failed.load(Ordering::Relaxed) && progress.report(stage, fraction).is_ok();
                if !keep_going {
                    stop_target.store(true, Ordering::Relaxed);
                }
                keep_going
            };
            let src = prepare(source, options, &Progress::new(&watch));
            if src.is_err() {
                stop_target.store(true, Ordering::Relaxed);
            }
            let tgt = target_job.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            match (src, tgt) {
                (Ok(s), Ok(t)) => Ok((s, t)),
                // the source stopped because the target failed: the target's error
                (Err(Error::Cancelled), Err(e)) if !matches!(e, Error::Cancelled) => Err(e),
                (Err(e), _) | (_, Err(e)) => Err(e),
            }
        });
    }
    let src = prepare(source, options, progress)?;
    Ok((src, prepare(target, options, progress)?))
}

/// Runs the whole pipeline from two meshes to dense maps: [`prepare`] both, then [`match_prepared`]. The flow
/// device is chosen once, before anything else ([`FlowEngine::new_blocking`]), so that `flow: gpu` without
/// a GPU fails at once.
///
/// `source`, `target`: closed genus-zero manifold meshes (any units, any size; each is normalised internally).
///
/// # Errors
/// The validation error of either mesh, numerical failures, [`Error::Cancelled`] when `progress` cancels,
/// [`Error::InvalidOption`] for bad options, [`Error::Gpu`] for `flow: gpu` without a usable GPU or when the
/// GPU fails under `flow: gpu` (on wasm32 `flow: gpu` needs [`run_async`]).
pub fn run(source: &TriMesh, target: &TriMesh, options: &MatchOptions, progress: &Progress) -> Result<MatchResult> {
    options.check()?;
    let mut engine = FlowEngine::new_blocking(options.flow)?;
    run_with(source, target, options, &mut engine, progress)
}

/// [`run`] with a given flow engine (reuse one GPU context for many runs, or inject one); the engine's own
/// device choice wins over `options.flow`.
///
/// # Errors
/// As [`run`].
pub fn run_with(source: &TriMesh, target: &TriMesh, options: &MatchOptions, engine: &mut FlowEngine, progress: &Progress) -> Result<MatchResult> {
    let (src, tgt) = prepare_pair(source, target, options, progress)?;
    match_prepared_with(&src, &tgt, options, engine, progress)
}

/// [`run`] for callers that can await the GPU (the browser: WebGPU answers through promises). The same
/// pipeline ([`match_prepared_async`]); the flow engine comes from [`FlowEngine::new`].
///
/// # Errors
/// As [`run`].
pub async fn run_async(source: &TriMesh, target: &TriMesh, options: &MatchOptions, progress: &Progress<'_>) -> Result<MatchResult> {
    options.check()?;
    let mut engine = FlowEngine::new(options.flow).await?;
    let (src, tgt) = prepare_pair(source, target, options, progress)?;
    match_prepared_async(&src, &tgt, options, &mut engine, progress).await
}

/// Matches two prepared shapes: rotation candidates, registration of each, maps from the best. Chooses the
/// flow device from `options.flow` ([`FlowEngine::new_blocking`]); to match many pairs on one GPU context use
/// [`match_prepared_with`].
///
/// # Errors
/// Numerical failures, [`Error::Cancelled`], [`Error::InvalidOption`] for bad options or prepared shapes
/// whose channel counts differ, [`Error::Gpu`] as in [`run`].
pub fn match_prepared(src: &PreparedShape, tgt: &PreparedShape, options: &MatchOptions, progress: &Progress) -> Result<MatchResult> {
    options.check()?;
    let mut engine = FlowEngine::new_blocking(options.flow)?;
    match_prepared_with(src, tgt, options, &mut engine, progress)
}

/// [`match_prepared`] on a given flow engine, synchronously: drives [`match_prepared_async`] to completion
/// with a no-op waker (every flow solve of a native engine, CPU or GPU, completes without waiting on a
/// waker).
///
/// # Errors
/// As [`match_prepared`]; [`Error::Gpu`] if a solve would have to wait (a wasm32 WebGPU engine: use
/// [`match_prepared_async`]).
pub fn match_prepared_with(
    src: &PreparedShape,
    tgt: &PreparedShape,
    options: &MatchOptions,
    engine: &mut FlowEngine,
    progress: &Progress,
) -> Result<MatchResult> {
    block_ready(match_prepared_async(src, tgt, options, engine, progress))
}

/// What the candidates are chosen by, one entry per candidate (`NaN` where a score was not computed).
struct CandidateScores<'a> {
    /// Symmetric signal residuals.
    residuals: &'a [f64],
    /// Extremity mismatches.
    mismatches: &'a [f64],
    /// Geodesic distortions of the registration's maps.
    distortions: &'a [f64],
    /// Geodesic distortions of the refined maps.
    refined_distortions: &'a [f64],
    /// Correlations of the smoothed mean curvature through the refined maps.
    curvature_correlations: &'a [f64],
    /// Extremities found on the source and on the target (`None` when not looked for).
    extremity_counts: Option<(usize, usize)>,
}

/// The candidate to finish: under [`SelectionCriterion::Extremities`] the smallest finite extremity
/// mismatch, ties (within [`SELECTION_TIE`]) decided by the residual, and the residual alone when no mismatch
/// is finite; under [`SelectionCriterion::Residual`] the smallest residual; under
/// [`SelectionCriterion::DistortionExtremities`] the smallest `distortion / best + mismatch / best` (the
/// distortion alone without finite mismatches, the residual without finite distortions); under
/// [`SelectionCriterion::ExtremitiesOrRefinedDistortion`] the smallest finite refined distortion when the
/// second smallest exceeds it [`DECISIVE_DISTORTION_RATIO`] times or when a shape has fewer than
/// [`MIN_DECIDING_EXTREMITIES`] extremities, otherwise as `Extremities`; under
/// [`SelectionCriterion::RefinedCurvature`] the largest finite curvature correlation (ties to the first),
/// as `ExtremitiesOrRefinedDistortion` when there is none. `None` when there is no candidate.
fn choose_candidate(scores: &CandidateScores, criterion: SelectionCriterion) -> Option<usize> {
    let CandidateScores { residuals, mismatches, distortions, refined_distortions, curvature_correlations, extremity_counts } = *scores;
    if criterion == SelectionCriterion::RefinedCurvature {
        let best = (0..curvature_correlations.len())
            .filter(|&i| curvature_correlations[i].is_finite())
            .max_by(|&a, &b| curvature_correlations[a].total_cmp(&curvature_correlations[b]).then(b.cmp(&a)));
        if best.is_some() {
            return best;
        }
    }
    let criterion = match criterion {
        SelectionCriterion::RefinedCurvature => SelectionCriterion::ExtremitiesOrRefinedDistortion,
        other => other,
    };
    let by_residual = |set: &mut dyn Iterator<Item = usize>| set.min_by(|&a, &b| residuals[a].total_cmp(&residuals[b]));
    let best_mismatch = smallest_finite(mismatches);
    let best_distortion = smallest_finite(distortions);
    if criterion == SelectionCriterion::ExtremitiesOrRefinedDistortion {
        let mut finite: Vec<usize> = (0..refined_distortions.len()).filter(|&i| refined_distortions[i].is_finite()).collect();
        finite.sort_by(|&a, &b| refined_distortions[a].total_cmp(&refined_distortions[b]));
        let few_extremities = extremity_counts.is_some_and(|(s, t)| s.min(t) < MIN_DECIDING_EXTREMITIES);
        match finite[..] {
            [first, second, ..] if refined_distortions[second] > DECISIVE_DISTORTION_RATIO * refined_distortions[first] => {
                return Some(first);
            }
            [first, ..] if few_extremities => return Some(first),
            _ => {}
        }
    }
    match criterion {
        SelectionCriterion::Extremities | SelectionCriterion::ExtremitiesOrRefinedDistortion if best_mismatch.is_finite() => {
            by_residual(&mut (0..residuals.len()).filter(|&i| mismatches[i] <= best_mismatch + SELECTION_TIE))
        }
        SelectionCriterion::DistortionExtremities if best_distortion.is_finite() && best_distortion > 0.0 => {
            let score = |i: usize| {
                let d = distortions[i] / best_distortion;
                if best_mismatch.is_finite() && best_mismatch > 0.0 {
                    d + mismatches[i] / best_mismatch
                } else {
                    d
                }
            };
            (0..residuals.len()).filter(|&i| score(i).is_finite()).min_by(|&a, &b| score(a).total_cmp(&score(b)))
        }
        _ => by_residual(&mut (0..residuals.len())),
    }
}

/// The spectral bases of the refinement: every eigenpair [`prepare`] solved for (the HKS's and the
/// refinement's), of both shapes on their unit-area copies.
fn spectral_bases(src: &PreparedShape, tgt: &PreparedShape) -> (SpectralBasis, SpectralBasis) {
    let mass = HksOptions::default().mass;
    crate::parallel::both(
        || SpectralBasis::new(&src.eigenpairs, &src.mesh.normalized_unit_area().0, mass),
        || SpectralBasis::new(&tgt.eigenpairs, &tgt.mesh.normalized_unit_area().0, mass),
    )
}

/// The forward vertex map of registered spheres (#V_s, #V_t unit vectors) refined as the pipeline refines
/// its maps: both nearest-vertex maps, [`refine::zoomout_pair`] with `zoomout`, anchored on the spheres.
/// The selection's score map ([`SelectionCriterion::RefinedCurvature`]); public for the laboratories.
///
/// # Errors
/// A degenerate sphere (no spatial index) or the refinement's errors.
pub fn refined_vertex_map(
    src_sphere: &[Vec3],
    source: &TriMesh,
    tgt_sphere: &[Vec3],
    target: &TriMesh,
    src_basis: &SpectralBasis,
    tgt_basis: &SpectralBasis,
    zoomout: &ZoomOutOptions,
) -> Result<Vec<usize>> {
    let (_, forward) = nearest_maps(src_sphere, &MeshLocator::try_new(tgt_sphere, &target.faces)?);
    let (_, backward) = nearest_maps(tgt_sphere, &MeshLocator::try_new(src_sphere, &source.faces)?);
    let anchors = Anchors { source: src_sphere, target: tgt_sphere };
    let (refined, _) = refine::zoomout_pair(src_basis, tgt_basis, &forward, &backward, Some(anchors), None, zoomout, &Progress::none(), STAGE_REFINEMENT)?;
    Ok(refined.vertices)
}

/// The shapes of a coarse trial registration of the rotation polish ([`MatchOptions::polish_gate`]).
struct CoarseTrial<'a> {
    src_sphere: &'a [Vec3],
    source: &'a TriMesh,
    src_channels: &'a [Vec<f64>],
    tgt_sphere: &'a [Vec3],
    target: &'a TriMesh,
    tgt_channels: &'a [Vec<f64>],
    opts: &'a RegistrationOptions,
    /// Levels to register (the coarse selection levels).
    levels: usize,
}

impl<'a> CoarseTrial<'a> {
    /// A registration (every level still to run) of the source sphere turned by `rotation`.
    fn registrar(&self, rotation: Mat3) -> Result<optical_flow::Registrar<'a>> {
        let start = rotate(self.src_sphere, rotation);
        optical_flow::Registrar::new(&start, &self.source.faces, self.src_channels, self.tgt_sphere, &self.target.faces, self.tgt_channels, self.opts)
    }

    /// The registration of the source sphere turned by `rotation`, run through the coarse levels on
    /// `engine`; `progress(level, stage, fraction)` hears each level's reports (level from 0; `false`
    /// cancels).
    async fn registered(
        &self,
        rotation: Mat3,
        engine: &mut FlowEngine,
        progress: &dyn Fn(usize, &str, f64) -> bool,
    ) -> Result<optical_flow::Registrar<'a>> {
        let mut reg = self.registrar(rotation)?;
        for level in 0..self.levels {
            let report = |stage: &str, f: f64| progress(level, stage, f);
            run_level(&mut reg, engine, &Progress::new(&report)).await?;
        }
        Ok(reg)
    }

    /// The symmetric residual after registering the source sphere turned by `rotation` through the coarse
    /// levels on `engine`.
    async fn residual(&self, rotation: Mat3, engine: &mut FlowEngine, progress: &Progress<'_>) -> Result<f64> {
        let reg = self.registered(rotation, engine, &|_, stage, f| progress.report(stage, f).is_ok()).await?;
        Ok(reg.symmetric_residual())
    }
}

/// The largest finite value of `values`; minus infinity when none is finite.
fn largest_finite(values: &[f64]) -> f64 {
    values.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max)
}

/// The smallest finite value of `values`; infinity when none is finite.
fn smallest_finite(values: &[f64]) -> f64 {
    values.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min)
}

/// Polls `fut` once with a no-op waker: the synchronous driver of the one (async) pipeline. Every future of
/// the pipeline is immediately ready except a WebGPU solve on wasm32, which is refused here (never a hang).
fn block_ready<T>(fut: impl Future<Output = Result<T>>) -> Result<T> {
    let mut fut = std::pin::pin!(fut);
    let mut cx = Context::from_waker(Waker::noop());
    match fut.as_mut().poll(&mut cx) {
        Poll::Ready(r) => r,
        Poll::Pending => Err(Error::Gpu("a GPU flow solve cannot complete synchronously here; use the async entry (run_async, matchMeshesAsync)".into())),
    }
}

/// Runs the rest of the current level of `reg`: sample, solve on `engine`, advect, until the level is done.
async fn run_level(reg: &mut optical_flow::Registrar<'_>, engine: &mut FlowEngine, progress: &Progress<'_>) -> Result<()> {
    let level = reg.levels_done();
    while reg.levels_done() == level {
        let Some(problem) = reg.next_problem(progress)? else { break };
        let flow = engine.solve(&problem).await?;
        reg.apply_flow(&flow, progress)?;
    }
    Ok(())
}

/// Matches two prepared shapes with the flow on `engine`: rotation candidates, registration of each on the
/// coarse levels, selection, the best finished, maps. The one implementation behind [`run`],
/// [`match_prepared`] (driven synchronously) and [`run_async`] (awaited); `options.flow` is not consulted
/// (the engine decides).
///
/// # Errors
/// As [`match_prepared`].
pub async fn match_prepared_async(
    src: &PreparedShape,
    tgt: &PreparedShape,
    options: &MatchOptions,
    engine: &mut FlowEngine,
    progress: &Progress<'_>,
) -> Result<MatchResult> {
    options.check()?;
    let notices_before = engine.notices().len();
    let solves_before = engine.solves();
    let (source, target) = (&src.mesh, &tgt.mesh);
    let mut timer = StageTimer::start();
    let mut stage_seconds = vec![
        ("sphere map (source)".to_string(), src.seconds.0),
        ("hks (source)".to_string(), src.seconds.1),
        ("sphere map (target)".to_string(), tgt.seconds.0),
        ("hks (target)".to_string(), tgt.seconds.1),
    ];

    let na = options.align_channels.min(src.channels.len());
    let src_align: Vec<&[f64]> = src.channels[..na].iter().map(|c| c.as_slice()).collect();
    let tgt_align: Vec<&[f64]> = tgt.channels[..na].iter().map(|c| c.as_slice()).collect();
    let align_opts =
        AlignOptions { bandwidth: options.bandwidth, max_candidates: options.max_candidates, ..AlignOptions::default() };
    let mut candidates = align::rotation_candidates_multi(
        &src.sphere,
        &source.faces,
        &src_align,
        &tgt.sphere,
        &target.faces,
        &tgt_align,
        &align_opts,
        progress,
    )?;
    // smoothed mean curvatures of both shapes, computed once when the half-turn gate or the selection needs them
    let mut curvatures: Option<(Vec<f64>, Vec<f64>)> = None;
    let curvatures_of = || -> Result<(Vec<f64>, Vec<f64>)> {
        Ok((smoothed_mean_curvature(source, CURVATURE_SMOOTHING)?, smoothed_mean_curvature(target, CURVATURE_SMOOTHING)?))
    };
    let mut rigid_curvature = vec![f64::NAN; candidates.len()];
    // the half turns and quarter turns (both gated the same way) and which of them are quarter turns
    let mut is_half_turn = vec![false; candidates.len()];
    let mut is_quarter_turn = vec![false; candidates.len()];
    let mut half_turns_dropped = 0;
    if options.half_turns || options.quarter_turns {
        if let (Some(best), Some(signal)) = (candidates.first().copied(), tgt.channels.last()) {
            let sep = align_opts.min_separation_degrees;
            let mut more: Vec<(align::RotationCandidate, bool)> = Vec::new();
            if options.half_turns {
                more.extend(align::half_turn_candidates(&best, &candidates, &tgt.sphere, signal, sep).into_iter().map(|c| (c, false)));
            }
            if options.quarter_turns {
                let offered: Vec<align::RotationCandidate> = candidates.iter().copied().chain(more.iter().map(|m| m.0)).collect();
                more.extend(align::quarter_turn_candidates(&best, &offered, &tgt.sphere, signal, sep).into_iter().map(|c| (c, true)));
            }
            if !more.is_empty() {
                let (hs, ht) = curvatures_of()?;
                let locator = MeshLocator::try_new(&tgt.sphere, &target.faces)?;
                let rigid = |r: Mat3| rigid_signal_correlation(&src.sphere, r, &locator, &hs, &ht);
                rigid_curvature[0] = rigid(best.rotation);
                // NaN (a constant curvature) drops every half turn: nothing tells them apart
                let floor = rigid_curvature[0] - options.half_turn_margin;
                for (c, quarter) in more {
                    let k = rigid(c.rotation);
                    if k >= floor {
                        candidates.push(c);
                        rigid_curvature.push(k);
                        is_half_turn.push(true);
                        is_quarter_turn.push(quarter);
                    } else {
                        half_turns_dropped += 1;
                    }
                }
                curvatures = Some((hs, ht));
            }
        }
    }
    timer.mark("rotational alignment");

    let reg_opts = options.registration_options();
    let nlev = reg_opts.levels.len();
    let restart_possible = options.selection_levels > 0 && options.selection_levels < nlev;
    let realign = options.realign > 0 && restart_possible;
    let use_landmarks = options.landmark_weight > 0.0 && restart_possible;
    let polish_gate = options.polish_gate.filter(|_| restart_possible);
    let restart = realign || use_landmarks || polish_gate.is_some();
    let coarse = if restart {
        options.selection_levels
    } else if options.selection_levels == 0 || candidates.len() < 2 {
        nlev
    } else {
        options.selection_levels.min(nlev)
    };
    // channels with the landmark distances appended (filled at the restart; declared here to outlive `best`)
    let src_channels: Vec<Vec<f64>>;
    let tgt_channels: Vec<Vec<f64>>;
    // every candidate (and, for the close calls, every nudged copy) registered on the coarse levels
    let trial = CoarseTrial {
        src_sphere: &src.sphere,
        source,
        src_channels: &src.channels,
        tgt_sphere: &tgt.sphere,
        target,
        tgt_channels: &tgt.channels,
        opts: &reg_opts,
        levels: coarse,
    };
    let mut regs = Vec::with_capacity(candidates.len());
    for (ci, candidate) in candidates.iter().enumerate() {
        let sub = progress_scaled(progress, ci as f64 / candidates.len() as f64 * coarse as f64 / nlev as f64, coarse as f64 / nlev as f64 / candidates.len() as f64);
        regs.push(trial.registered(candidate.rotation, engine, &|_, stage, f| sub(stage, f)).await?);
    }
    // selection after the coarse levels
    let scores: Vec<f64> = regs.iter().map(|r| r.symmetric_residual()).collect();
    let extremities = if regs.len() > 1 || use_landmarks {
        let finest = |shape: &PreparedShape| {
            let signal = shape.channels.last().map(|c| c.as_slice()).unwrap_or(&[]);
            signal_extremities(&shape.mesh, signal, EXTREMITY_RADIUS * shape.mesh.area().sqrt())
        };
        Some((finest(src), finest(tgt)))
    } else {
        None
    };
    let mismatches: Vec<f64> = match &extremities {
        Some((src_ext, tgt_ext)) if regs.len() > 1 => {
            regs.iter().map(|r| extremity_mismatch(source, r.src_positions(), src_ext, target, r.tgt_positions(), tgt_ext)).collect()
        }
        _ => vec![f64::NAN; regs.len()],
    };
    let several = regs.len() > 1;
    let wants_distortion =
        matches!(options.selection, SelectionCriterion::DistortionExtremities | SelectionCriterion::ExtremitiesOrRefinedDistortion);
    let probe = if several && wants_distortion { Some(DistortionProbe::new(source, target)?) } else { None };
    let mut curvatures = if several && options.selection == SelectionCriterion::RefinedCurvature {
        Some(match curvatures.take() {
            Some(c) => c,
            None => curvatures_of()?,
        })
    } else {
        None
    };
    let mut bases: Option<(SpectralBasis, SpectralBasis)> = None;
    let mut distortions = vec![f64::NAN; regs.len()];
    let mut refined_distortions = vec![f64::NAN; regs.len()];
    let mut curvature_correlations = vec![f64::NAN; regs.len()];
    // second gate of the half turns, after the coarse levels: the curvature through the coarse maps
    let mut coarse_curvature = vec![f64::NAN; regs.len()];
    let mut left_out = vec![false; regs.len()];
    if let Some((hs, ht)) = curvatures.as_ref().filter(|_| is_half_turn.iter().any(|&h| h)) {
        for (ci, r) in regs.iter().enumerate() {
            let locator = MeshLocator::try_new(r.tgt_positions(), &target.faces)?;
            let map: Vec<usize> = r.src_positions().iter().map(|p| locator.nearest_vertex(*p)).collect();
            coarse_curvature[ci] = signal_correlation(hs, ht, &map);
        }
        let top = largest_finite(&coarse_curvature);
        for ci in 0..regs.len() {
            left_out[ci] = is_half_turn[ci] && !(coarse_curvature[ci] >= top - options.half_turn_coarse_margin);
        }
    }
    // one candidate left by the second gate: kept without refining any maps for the selection
    let sole = match (0..regs.len()).filter(|&ci| !left_out[ci]).collect::<Vec<_>>()[..] {
        [only] if several => Some(only),
        _ => None,
    };
    // a quarter turn must be witnessed by the refined maps' geodesic distortion too (MatchOptions::quarter_turns)
    let witness_quarter_turns = options.quarter_turns
        && curvatures.is_some()
        && sole.is_none()
        && (0..regs.len()).any(|ci| is_quarter_turn[ci] && !left_out[ci]);
    let witness = if witness_quarter_turns && probe.is_none() { Some(DistortionProbe::new(source, target)?) } else { None };
    if (probe.is_some() || curvatures.is_some()) && sole.is_none() {
        progress.report(STAGE_SELECTION, 0.0)?;
        for (ci, r) in regs.iter().enumerate() {
            if left_out[ci] {
                continue;
            }
            match &probe {
                Some(probe) if options.selection == SelectionCriterion::DistortionExtremities => {
                    distortions[ci] = probe.of_spheres(r.src_positions(), r.tgt_positions())?;
                }
                _ => {
                    let (sb, tb) = bases.get_or_insert_with(|| spectral_bases(src, tgt));
                    let map = refined_vertex_map(r.src_positions(), source, r.tgt_positions(), target, sb, tb, &options.selection_zoomout)?;
                    if let Some(probe) = probe.as_ref().or(witness.as_ref()) {
                        refined_distortions[ci] = probe.of_vertex_map(&map)?;
                    }
                    if let Some((hs, ht)) = &curvatures {
                        curvature_correlations[ci] = signal_correlation(hs, ht, &map);
                    }
                }
            }
            progress.report(STAGE_SELECTION, (ci + 1) as f64 / regs.len() as f64)?;
        }
    }
    // the close calls scored again from nudged rotations, ranked by the mean (MatchOptions::selection_nudges)
    let mut nudged_curvature = vec![f64::NAN; regs.len()];
    if let Some((hs, ht)) = curvatures.as_ref().filter(|_| options.selection_nudges > 0 && sole.is_none()) {
        let top = largest_finite(&curvature_correlations);
        let close: Vec<usize> =
            (0..regs.len()).filter(|&ci| curvature_correlations[ci] >= top - options.selection_nudge_margin).collect();
        if close.len() >= 2 {
            let nudges = nudge_rotations(options.selection_nudges, options.selection_nudge_degrees);
            let total = (close.len() * nudges.len()) as f64;
            let done = std::cell::Cell::new(0.0);
            let report = |_: &str, f: f64| progress.report(STAGE_NUDGES, (done.get() + f) / total).is_ok();
            progress.report(STAGE_NUDGES, 0.0)?;
            for &ci in &close {
                let mut sum = curvature_correlations[ci];
                for q in &nudges {
                    let level_report = |level: usize, stage: &str, f: f64| report(stage, 0.9 * (level as f64 + f) / coarse as f64);
                    let r = trial.registered(*q * candidates[ci].rotation, engine, &level_report).await?;
                    let (sb, tb) = bases.get_or_insert_with(|| spectral_bases(src, tgt));
                    let map = refined_vertex_map(r.src_positions(), source, r.tgt_positions(), target, sb, tb, &options.selection_zoomout)?;
                    sum += signal_correlation(hs, ht, &map);
                    done.set(done.get() + 1.0);
                    progress.report(STAGE_NUDGES, done.get() / total)?;
                }
                nudged_curvature[ci] = sum / (nudges.len() + 1) as f64;
            }
        }
    }
    // the scores the selection ranks: the nudged means where the close calls were nudged
    let selection_curvature = if nudged_curvature.iter().any(|c| c.is_finite()) { &nudged_curvature } else { &curvature_correlations };
    let extremity_counts = extremities.as_ref().map(|(s, t)| (s.len(), t.len()));
    let candidate_scores = CandidateScores {
        residuals: &scores,
        mismatches: &mismatches,
        distortions: &distortions,
        refined_distortions: &refined_distortions,
        curvature_correlations: selection_curvature,
        extremity_counts,
    };
    // a tie of the nudged means: the least extremity mismatch among the tied (MatchOptions::selection_tie_margin)
    let top_nudged = largest_finite(&nudged_curvature);
    let tied: Vec<usize> = (0..regs.len())
        .filter(|&ci| options.selection_tie_margin > 0.0 && nudged_curvature[ci] >= top_nudged - options.selection_tie_margin)
        .collect();
    let tie_winner = if tied.len() >= 2 {
        tied.iter().copied().filter(|&ci| mismatches[ci].is_finite()).min_by(|&a, &b| mismatches[a].total_cmp(&mismatches[b]))
    } else {
        None
    };
    let mut chosen = sole
        .or(tie_winner)
        .or_else(|| choose_candidate(&candidate_scores, options.selection))
        .ok_or_else(|| Error::InvalidOption { name: "max_candidates", message: "no rotation candidate".into() })?;
    let least_distortion = smallest_finite(&refined_distortions);
    let witnessed = refined_distortions[chosen].is_finite() && refined_distortions[chosen] <= least_distortion;
    let quarter_turn_refused = witness_quarter_turns && is_quarter_turn[chosen] && !witnessed;
    if quarter_turn_refused {
        let without_quarter_turns: Vec<f64> =
            (0..regs.len()).map(|ci| if is_quarter_turn[ci] { f64::NAN } else { selection_curvature[ci] }).collect();
        let scores = CandidateScores { curvature_correlations: &without_quarter_turns, ..candidate_scores };
        chosen = choose_candidate(&scores, options.selection).unwrap_or(chosen);
    }
    // `remove`, not `swap_remove`: the reports below take the other registrars in candidate order
    let mut best = regs.remove(chosen);
    let mut rotation = candidates[chosen].rotation;
    let mut realign_degrees = 0.0;
    let mut polish = None;
    let landmarks = match &extremities {
        Some((src_ext, tgt_ext)) if use_landmarks => {
            matched_extremities(source, best.src_positions(), src_ext, target, best.tgt_positions(), tgt_ext, options.landmark_distance)
        }
        _ => Vec::new(),
    };
    let mut restart_opts = reg_opts.clone();
    if landmarks.is_empty() {
        src_channels = Vec::new();
        tgt_channels = Vec::new();
    } else {
        let (s_marks, t_marks): (Vec<usize>, Vec<usize>) = landmarks.iter().copied().unzip();
        src_channels = src.channels.iter().cloned().chain(geodesic_channels(source, &s_marks)?).collect();
        tgt_channels = tgt.channels.iter().cloned().chain(geodesic_channels(target, &t_marks)?).collect();
        let rows = if reg_opts.channel_weights.is_empty() { vec![vec![1.0; src.channels.len()]] } else { reg_opts.channel_weights.clone() };
        restart_opts.channel_weights = rows
            .into_iter()
            .map(|mut row| {
                row.extend(std::iter::repeat_n(options.landmark_weight, landmarks.len()));
                row
            })
            .collect();
    }
    let (src_restart, tgt_restart) =
        if landmarks.is_empty() { (&src.channels, &tgt.channels) } else { (&src_channels, &tgt_channels) };
    if restart {
        let mut start_positions = rotate(&src.sphere, candidates[chosen].rotation);
        // progress holds still during the repeated coarse levels (cancelling still works)
        let hold = progress_scaled(progress, coarse as f64 / nlev as f64, 0.0);
        for pass in 0..options.realign.max(1) {
            if pass > 0 {
                for _ in 0..coarse {
                    run_level(&mut best, engine, &Progress::new(&hold)).await?;
                }
            }
            if realign {
                let moved_source = align::least_squares_rotation(&start_positions, best.src_positions());
                let moved_target = align::least_squares_rotation(&tgt.sphere, best.tgt_positions());
                rotation = moved_target.transpose() * moved_source * rotation;
                start_positions = rotate(&src.sphere, rotation);
            }
            best = optical_flow::Registrar::new(&start_positions, &source.faces, src_restart, &tgt.sphere, &target.faces, tgt_restart, &restart_opts)?;
        }
        realign_degrees = align::axis_angle(rotation * candidates[chosen].rotation.transpose()).1.to_degrees();
        if let Some(gate) = polish_gate {
            let shapes = CoarseTrial { src_sphere: &src.sphere, source, src_channels: src_restart, tgt_sphere: &tgt.sphere, target, tgt_channels: tgt_restart, opts: &restart_opts, levels: coarse };
            let hold_progress = Progress::new(&hold);
            // the kept rotation's residual from `best` itself (it starts there): kept, it goes on from its
            // coarse levels instead of registering them twice
            for _ in 0..coarse {
                run_level(&mut best, engine, &hold_progress).await?;
            }
            let before = best.symmetric_residual();
            let (mut current, mut current_residual, mut trials) = (rotation, before, 1);
            // its own stage, in units of one coarse trial registration, the check at the finest level one more
            let units = (6 * options.polish_turns.len() + 1) as f64;
            if before > gate {
                let done = std::cell::Cell::new(0usize);
                let report = |_: &str, _: f64| progress.report(STAGE_POLISH, done.get() as f64 / units).is_ok();
                let polish_progress = Progress::new(&report);
                polish_progress.report(STAGE_POLISH, 0.0)?;
                for &degrees in &options.polish_turns {
                    let mut round_best: Option<(f64, Mat3)> = None;
                    for axis in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
                        let turned = Mat3::from_axis_angle(axis, degrees.to_radians()) * current;
                        let r = shapes.residual(turned, engine, &polish_progress).await?;
                        trials += 1;
                        done.set(done.get() + 1);
                        if round_best.is_none_or(|(b, _)| r < b) {
                            round_best = Some((r, turned));
                        }
                    }
                    if let Some((r, turned)) = round_best.filter(|(r, _)| *r < current_residual) {
                        (current, current_residual) = (turned, r);
                    }
                }
                progress.report(STAGE_POLISH, (units - 1.0) / units)?;
            }
            let (mut degrees, mut fine_residuals) = (0.0, None);
            if current_residual < before {
                // the check of the polished rotation: both registrations run every level, the one with the
                // smaller symmetric residual at the finest level is kept
                let mut polished = shapes.registrar(current)?;
                let report = |_: &str, _: f64| progress.report(STAGE_POLISH, (units - 0.5) / units).is_ok();
                let hold_polish = Progress::new(&report);
                while !polished.is_done() {
                    run_level(&mut polished, engine, &hold_polish).await?;
                }
                while !best.is_done() {
                    run_level(&mut best, engine, &hold_polish).await?;
                }
                progress.report(STAGE_POLISH, 1.0)?;
                let fine = (best.symmetric_residual(), polished.symmetric_residual());
                fine_residuals = Some(fine);
                if fine.1 < fine.0 {
                    degrees = align::rotation_angle_between(current, rotation).to_degrees();
                    rotation = current;
                    best = polished;
                }
            }
            polish = Some(PolishReport { residual_before: before, residual_after: current_residual, fine_residuals, degrees, trials });
        }
    }
    let rest = 1.0 - coarse as f64 / nlev as f64;
    let sub = progress_scaled(progress, 1.0 - rest, rest);
    while !best.is_done() {
        run_level(&mut best, engine, &Progress::new(&sub)).await?;
    }
    let mut reports: Vec<CandidateReport> = Vec::with_capacity(candidates.len());
    let mut others = regs.into_iter();
    for (ci, cand) in candidates.iter().enumerate() {
        let (residual, inverted, finished) = if ci == chosen {
            (best.residual(), (count_inverted(best.src_positions(), &source.faces), count_inverted(best.tgt_positions(), &target.faces)), true)
        } else {
            let r = others.next().expect("one registrar per candidate");
            (r.residual(), (count_inverted(r.src_positions(), &source.faces), count_inverted(r.tgt_positions(), &target.faces)), coarse == nlev)
        };
        reports.push(CandidateReport {
            candidate: *cand,
            angle_degrees: align::axis_angle(cand.rotation).1.to_degrees(),
            selection_score: scores[ci],
            extremity_mismatch: mismatches[ci],
            geodesic_distortion: distortions[ci],
            refined_distortion: refined_distortions[ci],
            curvature_correlation: curvature_correlations[ci],
            nudged_curvature_correlation: nudged_curvature[ci],
            rigid_curvature_correlation: rigid_curvature[ci],
            half_turn: is_half_turn[ci] && !is_quarter_turn[ci],
            quarter_turn: is_quarter_turn[ci],
            coarse_curvature_correlation: coarse_curvature[ci],
            left_after_coarse_levels: left_out[ci],
            residual,
            inverted,
            finished,
        });
    }
    let mut reg = best.finish();
    timer.mark("registration");

    let mut maps = nearest_pair_maps(&reg, source, target, progress)?;
    timer.mark("maps");
    let mut reregistration = Vec::new();
    let (mut agreement, mut thorough) = (None, None);
    if options.refinement == Refinement::Zoomout {
        let bases = bases.take().unwrap_or_else(|| spectral_bases(src, tgt));
        // the refinement's descriptors, from the curvatures the selection and the re-registration use too
        let descriptors = if options.zoomout.descriptor_weight > 0.0 {
            let (hs, ht) = match &curvatures {
                Some(c) => c,
                None => curvatures.insert(curvatures_of()?),
            };
            Some(refinement_descriptors(hs, ht, &src.channels, &tgt.channels, options.hks_descriptor_weight))
        } else {
            None
        };
        maps = refined_pair_maps(&maps, &reg, source, target, &bases, descriptors.as_ref(), &options.zoomout, progress, STAGE_REFINEMENT)?;
        timer.mark(STAGE_REFINEMENT);
        let (gate, rounds) = match options.reregister_gate {
            Some(gate) => (gate, options.reregister_rounds),
            None => (f64::INFINITY, 0),
        };
        // the meshes' positions at unit area, made on the first fusion ([`fused_pair_maps`])
        let mut unit_positions: Option<(Vec<Vec3>, Vec<Vec3>)> = None;
        while reregistration.len() < rounds {
            // each round its share of the stage's progress
            let at = |f: f64| (reregistration.len() as f64 + f) / rounds as f64;
            // the rotation the refined maps imply, between the spheres as the sphere maps left them
            let (mut from, mut onto): (Vec<Vec3>, Vec<Vec3>) = maps.forward_vertices.iter().enumerate().map(|(i, &j)| (src.sphere[i], tgt.sphere[j])).unzip();
            from.extend(maps.backward_vertices.iter().map(|&i| src.sphere[i]));
            onto.extend(tgt.sphere.iter().copied());
            let implied = align::least_squares_rotation(&from, &onto);
            let degrees = align::rotation_angle_between(implied, rotation).to_degrees();
            let before = bijectivity(source, &maps.forward_vertices, &maps.backward_vertices, target.vertex_count()).round_trip_mean;
            let mut report = ReregistrationReport { degrees, round_trips: (before, None), agreements: None, kept: false, trials: Vec::new() };
            if degrees > gate {
                progress.report(STAGE_REREGISTRATION, at(0.0))?;
                let (hs, ht) = match &curvatures {
                    Some(c) => c,
                    None => curvatures.insert(curvatures_of()?),
                };
                let old = MapAgreement::of(&maps.forward_vertices, &maps.backward_vertices, (hs, ht), src, tgt);
                let steps = &options.reregister_steps;
                // the start passing the test with the highest curvature agreement so far: (trial, maps, registration, rotation)
                let mut best: Option<(usize, PairMaps, optical_flow::Registration, Mat3)> = None;
                for (k, &step) in steps.iter().enumerate() {
                    let share = |f: f64| at((k as f64 + f) / steps.len() as f64);
                    let hold = |_: &str, _: f64| progress.report(STAGE_REREGISTRATION, share(0.0)).is_ok();
                    let start_rotation = if step == 1.0 { implied } else { slerp_rotation(rotation, implied, step) };
                    let start = rotate(&src.sphere, start_rotation);
                    let mut again = optical_flow::Registrar::new(&start, &source.faces, src_restart, &tgt.sphere, &target.faces, tgt_restart, &restart_opts)?;
                    while !again.is_done() {
                        run_level(&mut again, engine, &Progress::new(&hold)).await?;
                    }
                    let again = again.finish();
                    let hold = |_: &str, _: f64| progress.report(STAGE_REREGISTRATION, share(0.5)).is_ok();
                    let nearest = nearest_pair_maps(&again, source, target, &Progress::new(&hold))?;
                    let mut refined = refined_pair_maps(&nearest, &again, source, target, &bases, descriptors.as_ref(), &options.zoomout, &Progress::new(&hold), STAGE_REREGISTRATION)?;
                    let test = |m: &PairMaps| {
                        let after = bijectivity(source, &m.forward_vertices, &m.backward_vertices, target.vertex_count()).round_trip_mean;
                        let new = MapAgreement::of(&m.forward_vertices, &m.backward_vertices, (hs, ht), src, tgt);
                        (after, new, passes_keep_test(options, (before, &old), (after, &new)))
                    };
                    let (mut after, mut new, mut passes) = test(&refined);
                    let mut fused_patches = None;
                    // a start that fails the test is fused with the round's first maps and tested again
                    if let Some(threshold) = options.reregister_fusion.filter(|_| !passes) {
                        let unit = unit_positions.get_or_insert_with(|| (unit_area_positions(source), unit_area_positions(target)));
                        let (fused, patches) = fused_pair_maps(&maps, &refined, source, target, unit, &bases, threshold);
                        fused_patches = Some(patches);
                        if patches.1 > 0 {
                            (after, new, passes) = test(&fused);
                            refined = fused;
                        }
                    }
                    report.trials.push(ReregistrationTrial { step, round_trip: after, agreement: new, passes, kept: false, fused_patches });
                    if passes && best.as_ref().is_none_or(|b| new.curvature > report.trials[b.0].agreement.curvature) {
                        best = Some((k, refined, again, start_rotation));
                    }
                    progress.report(STAGE_REREGISTRATION, share(1.0))?;
                }
                if let Some((k, refined, again, start_rotation)) = best {
                    report.trials[k].kept = true;
                    report.kept = true;
                    (maps, reg, rotation) = (refined, again, start_rotation);
                }
                let shown = *report.reported_trial().expect("one trial per step");
                report.round_trips.1 = Some(shown.round_trip);
                report.agreements = Some((old, shown.agreement));
            }
            let go_on = report.kept;
            reregistration.push(report);
            if !go_on {
                break;
            }
        }
        if reregistration.iter().any(|r| r.round_trips.1.is_some()) {
            progress.report(STAGE_REREGISTRATION, 1.0)?;
        }
        if rounds > 0 {
            timer.mark(STAGE_REREGISTRATION);
        }
        if descriptors.is_some() {
            let (hs, ht) = match &curvatures {
                Some(c) => c,
                None => curvatures.insert(curvatures_of()?),
            };
            let before = MapAgreement::of(&maps.forward_vertices, &maps.backward_vertices, (hs, ht), src, tgt);
            agreement = Some(before);
            if options.thorough_gate.is_some_and(|gate| before.hks < gate) {
                // the nearest maps report as the thorough refinement's start (cancellable, no stage repeated)
                let hold = |_: &str, _: f64| progress.report(STAGE_THOROUGH, 0.0).is_ok();
                let nearest = nearest_pair_maps(&reg, source, target, &Progress::new(&hold))?;
                let descriptors = refinement_descriptors(hs, ht, &src.channels, &tgt.channels, options.thorough_hks_descriptor_weight);
                let zoomout = ZoomOutOptions { descent_from: usize::MAX, ..options.zoomout.clone() };
                let again = refined_pair_maps(&nearest, &reg, source, target, &bases, Some(&descriptors), &zoomout, progress, STAGE_THOROUGH)?;
                let after = MapAgreement::of(&again.forward_vertices, &again.backward_vertices, (hs, ht), src, tgt);
                let kept = after.hks > before.hks && after.curvature >= before.curvature;
                if kept {
                    maps = again;
                    agreement = Some(after);
                }
                thorough = Some(ThoroughReport { before, after, kept });
                timer.mark(STAGE_THOROUGH);
            }
        }
    }
    let PairMaps { forward, forward_vertices, backward, backward_vertices, changed: refinement_changed } = maps;
    let (gpu_solves, cpu_solves) = {
        let now = engine.solves();
        (now.0 - solves_before.0, now.1 - solves_before.1)
    };
    stage_seconds.extend(timer.stages);

    let report = MatchReport {
        options: options.clone(),
        sizes: [(source.vertex_count(), source.face_count()), (target.vertex_count(), target.face_count())],
        stage_seconds,
        sphere: [src.sphere_diagnostics.clone(), tgt.sphere_diagnostics.clone()],
        half_turns_dropped,
        quarter_turn_refused,
        selection_tie: tie_winner.is_some(),
        chosen,
        rotation: rows(rotation),
        realign_degrees,
        polish,
        reregistration,
        agreement,
        thorough,
        landmarks,
        extremity_counts,
        refinement_changed,
        candidates: reports,
        bijectivity: bijectivity(source, &forward_vertices, &backward_vertices, target.vertex_count()),
        flow_device: if gpu_solves > 0 && cpu_solves == 0 { "gpu" } else { "cpu" }.into(),
        flow_adapter: engine.adapter_name().map(str::to_string),
        flow_notices: engine.run_notices(notices_before),
        flow_solves: (gpu_solves, cpu_solves),
    };
    Ok(MatchResult {
        forward,
        forward_vertices,
        backward,
        backward_vertices,
        source_sphere: reg.src_positions,
        target_sphere: reg.tgt_positions,
        source_sphere_initial: rotate(&src.sphere, rotation),
        target_sphere_initial: tgt.sphere.clone(),
        report,
    })
}

/// The flow solver of one or more runs: the CPU kernel ([`FlowProblem::solve_cpu`]) or a GPU context
/// (feature `gpu`: `optical_flow::gpu::solve_flow_gpu`), chosen once from a [`FlowDevice`], with the
/// fallback rules of [`FlowDevice::Auto`] and [`FlowDevice::Gpu`]. The GPU context (device, queue, compiled
/// pipelines) is created once per engine, not per solve.
///
/// Counters ([`Self::solves`]) and notices ([`Self::notices`]) accumulate over the engine's life; each
/// [`MatchReport`] carries its own run's share.
#[derive(Debug)]
pub struct FlowEngine {
    requested: FlowDevice,
    #[cfg(feature = "gpu")]
    gpu: Option<optical_flow::gpu::GpuContext>,
    adapter: Option<String>,
    notices: Vec<String>,
    /// The first `choice_notices` notices say why the engine was made as it is: every report repeats them.
    choice_notices: usize,
    gpu_solves: usize,
    cpu_solves: usize,
}

/// The message of a [`Error::Gpu`] without its "GPU error: " prefix (other errors as displayed).
#[cfg(feature = "gpu")]
fn gpu_message(e: &Error) -> String {
    match e {
        Error::Gpu(m) => m.clone(),
        other => other.to_string(),
    }
}

impl FlowEngine {
    /// The CPU kernel, no GPU looked for.
    pub fn cpu() -> Self {
        Self::cpu_for(FlowDevice::Cpu)
    }

    fn cpu_for(requested: FlowDevice) -> Self {
        Self {
            requested,
            #[cfg(feature = "gpu")]
            gpu: None,
            adapter: None,
            notices: Vec::new(),
            choice_notices: 0,
            gpu_solves: 0,
            cpu_solves: 0,
        }
    }

    /// Chooses the device synchronously. `Cpu`: the CPU kernel. `Auto`: a GPU context when an adapter
    /// exists and is not a software one, else the CPU with a notice saying why. `Gpu`: a context on any
    /// adapter. Natively the context is created here (`GpuContext::new_blocking`); on wasm32, where WebGPU
    /// can only be awaited, `Auto` gives the CPU (with a notice) and `Gpu` an error: use [`Self::new`].
    ///
    /// # Errors
    /// [`Error::Gpu`] for `Gpu` when no usable adapter exists (or the build has no `gpu` feature, or on
    /// wasm32).
    pub fn new_blocking(device: FlowDevice) -> Result<Self> {
        Self::choose_blocking(device).map(Self::chosen)
    }

    /// Marks the notices so far as the reasons of the engine's choice (repeated in every report).
    fn chosen(mut self) -> Self {
        self.choice_notices = self.notices.len();
        self
    }

    fn choose_blocking(device: FlowDevice) -> Result<Self> {
        if device == FlowDevice::Cpu {
            return Ok(Self::cpu());
        }
        #[cfg(all(feature = "gpu", not(target_arch = "wasm32")))]
        {
            Self::from_context(device, optical_flow::gpu::GpuContext::new_blocking())
        }
        #[cfg(all(feature = "gpu", target_arch = "wasm32"))]
        {
            Self::unavailable(device, "WebGPU can only be awaited: the synchronous entry runs the flow on the CPU (use the async entry)")
        }
        #[cfg(not(feature = "gpu"))]
        {
            Self::unavailable(device, "this build has no GPU flow path (cargo feature `gpu` off)")
        }
    }

    /// [`Self::new_blocking`] for callers that can await: on wasm32 it requests a WebGPU adapter and device
    /// (the browser's promises); natively it is the same as [`Self::new_blocking`].
    ///
    /// # Errors
    /// As [`Self::new_blocking`].
    pub async fn new(device: FlowDevice) -> Result<Self> {
        #[cfg(all(feature = "gpu", target_arch = "wasm32"))]
        if device != FlowDevice::Cpu {
            return Self::from_context(device, optical_flow::gpu::GpuContext::new().await).map(Self::chosen);
        }
        Self::new_blocking(device)
    }

    #[cfg(any(not(feature = "gpu"), target_arch = "wasm32"))]
    fn unavailable(device: FlowDevice, why: &str) -> Result<Self> {
        if device == FlowDevice::Gpu {
            return Err(Error::Gpu(format!("flow: gpu: {why}")));
        }
        let mut e = Self::cpu_for(device);
        e.notices.push(format!("flow on the CPU: {why}"));
        Ok(e)
    }

    #[cfg(feature = "gpu")]
    fn from_context(device: FlowDevice, ctx: Result<optical_flow::gpu::GpuContext>) -> Result<Self> {
        match ctx {
            Ok(ctx) if device == FlowDevice::Auto && ctx.is_cpu_adapter() => {
                let mut e = Self::cpu_for(device);
                e.notices.push(format!(
                    "flow on the CPU: GPU adapter '{}' is a software renderer, slower than the CPU kernel (flow: gpu forces it)",
                    ctx.adapter_name()
                ));
                e.adapter = Some(ctx.adapter_name().to_string());
                Ok(e)
            }
            Ok(ctx) => Ok(Self::with_context(ctx, device)),
            Err(err) if device == FlowDevice::Gpu => Err(Error::Gpu(format!("flow: gpu: {}", gpu_message(&err)))),
            Err(err) => {
                let mut e = Self::cpu_for(device);
                e.notices.push(format!("flow on the CPU: no usable GPU adapter ({})", gpu_message(&err)));
                Ok(e)
            }
        }
    }

    /// An engine on a given GPU context (tests inject devices with chosen limits or poll timeouts this way).
    /// `requested` sets the failure rule: [`FlowDevice::Gpu`] turns a GPU failure into an error, anything
    /// else falls back to the CPU kernel with a notice.
    #[cfg(feature = "gpu")]
    pub fn with_context(ctx: optical_flow::gpu::GpuContext, requested: FlowDevice) -> Self {
        let mut e = Self::cpu_for(requested);
        e.adapter = Some(ctx.adapter_name().to_string());
        e.gpu = Some(ctx);
        e
    }

    /// The device this engine was made for (its failure rule).
    pub fn requested(&self) -> FlowDevice {
        self.requested
    }

    /// "gpu" while the next solve goes to the GPU, else "cpu".
    pub fn device(&self) -> &'static str {
        #[cfg(feature = "gpu")]
        if self.gpu.is_some() {
            return "gpu";
        }
        "cpu"
    }

    /// The GPU adapter's name when one was found (used or not).
    pub fn adapter_name(&self) -> Option<&str> {
        self.adapter.as_deref()
    }

    /// The notices so far (why the CPU was chosen, a GPU failure and the fallback), one line each.
    pub fn notices(&self) -> &[String] {
        &self.notices
    }

    /// The notices for a run that began when `notices().len()` was `before`: the reasons of the engine's
    /// choice, then what happened since.
    fn run_notices(&self, before: usize) -> Vec<String> {
        let mut out = self.notices[..self.choice_notices].to_vec();
        out.extend_from_slice(&self.notices[before.max(self.choice_notices)..]);
        out
    }

    /// Solves run so far: (on the GPU, on the CPU).
    pub fn solves(&self) -> (usize, usize) {
        (self.gpu_solves, self.cpu_solves)
    }

    /// Solves one flow problem (the result is faces x 2 x height x width, pixels, as
    /// [`FlowProblem::solve_cpu`]). On the GPU when the engine has a context; when the GPU fails (any
    /// error, or a result of the wrong length or with non-finite values), the context is dropped and this
    /// and every later solve run on the CPU, with a notice, unless the engine was made for
    /// [`FlowDevice::Gpu`]. Natively the GPU solve blocks (bounded by the context's poll timeout), so the
    /// future is always ready; on wasm32 it awaits the browser.
    ///
    /// # Errors
    /// [`Error::Gpu`] when the GPU fails and the engine was made for [`FlowDevice::Gpu`].
    pub async fn solve(&mut self, problem: &FlowProblem) -> Result<Vec<f32>> {
        #[cfg(feature = "gpu")]
        {
            let attempt = match &self.gpu {
                Some(ctx) => Some(Self::solve_gpu(ctx, problem).await),
                None => None,
            };
            match attempt {
                Some(Ok(flow)) => {
                    self.gpu_solves += 1;
                    return Ok(flow);
                }
                Some(Err(err)) => {
                    let msg = gpu_message(&err);
                    if self.requested == FlowDevice::Gpu {
                        return Err(Error::Gpu(format!("{msg} (flow: gpu; flow: auto would finish the run on the CPU)")));
                    }
                    self.gpu = None;
                    self.notices.push(format!(
                        "the GPU flow failed after {} solves ({msg}); the run finishes on the CPU kernel from the same state",
                        self.gpu_solves
                    ));
                }
                None => {}
            }
        }
        self.cpu_solves += 1;
        Ok(problem.solve_cpu())
    }

    #[cfg(feature = "gpu")]
    async fn solve_gpu(ctx: &optical_flow::gpu::GpuContext, p: &FlowProblem) -> Result<Vec<f32>> {
        #[cfg(not(target_arch = "wasm32"))]
        let flow = optical_flow::gpu::solve_flow_gpu_blocking(ctx, &p.img0, &p.img1, &p.weights, &p.settings)?;
        #[cfg(target_arch = "wasm32")]
        let flow = optical_flow::gpu::solve_flow_gpu(ctx, &p.img0, &p.img1, &p.weights, &p.settings).await?;
        if flow.len() != p.flow_len() {
            return Err(Error::Gpu(format!("the GPU returned {} flow values, expected {}", flow.len(), p.flow_len())));
        }
        if let Some(i) = flow.iter().position(|v| !v.is_finite()) {
            return Err(Error::Gpu(format!("the GPU returned a non-finite flow value (index {i})")));
        }
        Ok(flow)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nudges_turn_by_their_angle_about_spread_axes() {
        for n in [1, 2, 4, 8] {
            let nudges = nudge_rotations(n, 1.5);
            assert_eq!(nudges.len(), n);
            let axes: Vec<Vec3> = nudges
                .iter()
                .map(|q| {
                    let (axis, angle) = glam::DQuat::from_mat3(q).to_axis_angle();
                    assert!((angle.to_degrees() - 1.5).abs() < 1e-9, "{n} nudges: a turn of {} deg", angle.to_degrees());
                    assert!((q.determinant() - 1.0).abs() < 1e-12);
                    axis
                })
                .collect();
            // spread: no two axes within 50 deg of each other when there are at most 8 of them
            for i in 0..n {
                for k in 0..i {
                    let deg = axes[i].angle_between(axes[k]).to_degrees();
                    assert!(deg > 50.0, "{n} nudges: axes {i} and {k} {deg:.1} deg apart");
                }
            }
        }
        assert_eq!(nudge_rotations(4, 1.0), nudge_rotations(4, 1.0), "deterministic");
    }

    /// The keep test on the figures of Sumner pairs' first re-registration rounds (`cubecorr match`,
    /// `MatchReport::reregistration[0]`; docs/registration.md sections 25-27).
    #[test]
    fn keep_test_bounds_the_hks_fall_of_a_shorter_round_trip() {
        let agreement = |curvature: f64, hks: f64| MapAgreement { curvature, hks };
        let defaults = MatchOptions::default();
        let unbounded = MatchOptions { reregister_round_trip_hks_tolerance: None, ..MatchOptions::default() };
        // lion-07 -> lion-06, halfway start: a round trip a little shorter, a part in the wrong place
        let (first, half) = ((0.012716, &agreement(0.5805, 0.9601)), (0.012292, &agreement(0.5320, 0.8307)));
        assert!(!passes_keep_test(&defaults, first, half));
        assert!(passes_keep_test(&unbounded, first, half), "the nineteenth session's rule kept it");
        // lion-04 -> lion-06, halfway start: shorter, the HKS agreement about the same (mean NGE 0.0558 -> 0.0507)
        let (first, half) = ((0.014398, &agreement(0.7011, 0.9492)), (0.013618, &agreement(0.6290, 0.9516)));
        assert!(passes_keep_test(&defaults, first, half));
        // a fall just inside and just outside the tolerance, and a longer round trip
        let old = agreement(0.70, 0.95);
        assert!(passes_keep_test(&defaults, (0.0144, &old), (0.0136, &agreement(0.60, 0.935))));
        assert!(!passes_keep_test(&defaults, (0.0144, &old), (0.0136, &agreement(0.60, 0.925))));
        assert!(!passes_keep_test(&defaults, (0.0144, &old), (0.0150, &agreement(0.60, 0.95))));
        // lion-07 -> lion-06, full step: the curvature rises but the HKS agreement falls (0.9601 -> 0.7416)
        let first = (0.012716, &agreement(0.5805, 0.9601));
        assert!(!passes_keep_test(&defaults, first, (0.017617, &agreement(0.6497, 0.7416))));
        // the agreement rule alone: a longer round trip, curvature clearly better, HKS about the same
        assert!(passes_keep_test(&defaults, (0.0141, &agreement(0.658, 0.90)), (0.0287, &agreement(0.805, 0.91))));
        // a NaN HKS agreement leaves a shorter round trip to decide
        assert!(passes_keep_test(&defaults, (0.0144, &agreement(0.7, f64::NAN)), (0.0136, &agreement(0.6, f64::NAN))));
    }

    #[test]
    fn map_agreement_keeps_only_a_clear_curvature_rise_without_an_hks_fall() {
        let old = MapAgreement { curvature: 0.60, hks: 0.90 };
        let with = |curvature, hks| MapAgreement { curvature, hks };
        // a rise over the margin with the HKS level, risen or fallen within the tolerance
        assert!(with(0.70, 0.90).clearly_better_than(&old, 0.005, 0.02));
        assert!(with(0.70, 0.95).clearly_better_than(&old, 0.005, 0.02));
        assert!(with(0.70, 0.885).clearly_better_than(&old, 0.005, 0.02));
        // a rise within the margin, or with the HKS fallen further than the tolerance
        assert!(!with(0.604, 0.95).clearly_better_than(&old, 0.005, 0.02));
        assert!(!with(0.80, 0.85).clearly_better_than(&old, 0.005, 0.02));
        // a fall
        assert!(!with(0.50, 0.95).clearly_better_than(&old, 0.005, 0.02));
        // NaN (a constant signal) never keeps
        assert!(!with(f64::NAN, 0.95).clearly_better_than(&old, 0.005, 0.02));
        assert!(!with(0.70, f64::NAN).clearly_better_than(&old, 0.005, 0.02));
        assert!(!with(0.70, 0.90).clearly_better_than(&with(f64::NAN, 0.9), 0.005, 0.02));
    }

    #[test]
    fn candidate_choice_rules() {
        const NAN3: [f64; 3] = [f64::NAN; 3];
        // five extremities on each shape: enough for the extremities to decide
        let pick = |residuals: &[f64], mismatches: &[f64], distortions: &[f64], refined_distortions: &[f64], criterion| {
            let scores = CandidateScores {
                residuals,
                mismatches,
                distortions,
                refined_distortions,
                curvature_correlations: &[f64::NAN; 3],
                extremity_counts: Some((5, 5)),
            };
            choose_candidate(&scores, criterion)
        };
        let residuals = [0.20, 0.25, 0.22];
        // the residual alone
        assert_eq!(pick(&residuals, &[0.10, 0.05, 0.2], &NAN3, &NAN3, SelectionCriterion::Residual), Some(0));
        // the smallest mismatch wins over a smaller residual
        assert_eq!(pick(&residuals, &[0.10, 0.05, 0.2], &NAN3, &NAN3, SelectionCriterion::Extremities), Some(1));
        // mismatches within the tie margin: the residual decides among them (not among the rest)
        assert_eq!(pick(&residuals, &[0.052, 0.05, 0.2], &NAN3, &NAN3, SelectionCriterion::Extremities), Some(0));
        assert_eq!(pick(&residuals, &[0.2, 0.05, 0.052], &NAN3, &NAN3, SelectionCriterion::Extremities), Some(2));
        // no finite mismatch: the residual; NaN entries never win
        assert_eq!(pick(&residuals, &NAN3, &NAN3, &NAN3, SelectionCriterion::Extremities), Some(0));
        assert_eq!(pick(&residuals, &[f64::NAN, 0.3, f64::NAN], &NAN3, &NAN3, SelectionCriterion::Extremities), Some(1));
        assert_eq!(pick(&[], &[], &[], &[], SelectionCriterion::Extremities), None);
        // distortion + mismatch, each relative to its best: 1.0 + 2.0, 2.0 + 1.0, 1.2 + 1.2 -> candidate 2
        let d = [0.05, 0.10, 0.06];
        let m = [0.10, 0.05, 0.06];
        assert_eq!(pick(&residuals, &m, &d, &NAN3, SelectionCriterion::DistortionExtremities), Some(2));
        // no finite mismatch: the distortion alone; no finite distortion: the residual
        assert_eq!(pick(&residuals, &NAN3, &d, &NAN3, SelectionCriterion::DistortionExtremities), Some(0));
        assert_eq!(pick(&residuals, &m, &NAN3, &NAN3, SelectionCriterion::DistortionExtremities), Some(0));
        // refined distortion: decisive (second smallest > 2 x smallest) overrides the extremities ...
        let ext = SelectionCriterion::ExtremitiesOrRefinedDistortion;
        let m = [0.10, 0.05, 0.2];
        assert_eq!(pick(&residuals, &m, &NAN3, &[0.03, 0.12, 0.07], ext), Some(0));
        // ... not decisive (0.05 vs 0.09): the extremities decide, as under Extremities
        assert_eq!(pick(&residuals, &m, &NAN3, &[0.05, 0.12, 0.09], ext), Some(1));
        // fewer than two finite distortions: the extremities
        assert_eq!(pick(&residuals, &m, &NAN3, &[0.01, f64::NAN, f64::NAN], ext), Some(1));
        assert_eq!(pick(&residuals, &m, &NAN3, &NAN3, ext), Some(1));
        // a NaN never counts as the smallest or second smallest
        assert_eq!(pick(&residuals, &m, &NAN3, &[f64::NAN, 0.19, 0.1], ext), Some(1));
        assert_eq!(pick(&residuals, &m, &NAN3, &[f64::NAN, 0.21, 0.1], ext), Some(2));
        // too few extremities on either shape: the smallest refined distortion, however close
        let with_counts = |counts| CandidateScores {
            residuals: &residuals,
            mismatches: &m,
            distortions: &NAN3,
            refined_distortions: &[0.05, 0.12, 0.049],
            curvature_correlations: &NAN3,
            extremity_counts: Some(counts),
        };
        assert_eq!(choose_candidate(&with_counts((2, 5)), ext), Some(2));
        assert_eq!(choose_candidate(&with_counts((6, 1)), ext), Some(2));
        assert_eq!(choose_candidate(&with_counts((3, 3)), ext), Some(1));
        // ... but never under the other criteria, and not without a finite refined distortion
        let scores = with_counts((2, 2));
        assert_eq!(choose_candidate(&scores, SelectionCriterion::Extremities), Some(1));
        let scores = CandidateScores { refined_distortions: &NAN3, ..scores };
        assert_eq!(choose_candidate(&scores, ext), Some(1));
        // the curvature: the largest finite correlation, whatever the other scores say; ties to the first
        let curv = SelectionCriterion::RefinedCurvature;
        let with = |c: &'static [f64; 3]| CandidateScores { curvature_correlations: c, ..scores };
        assert_eq!(choose_candidate(&with(&[0.90, 0.95, f64::NAN]), curv), Some(1));
        assert_eq!(choose_candidate(&with(&[0.95, 0.90, 0.95]), curv), Some(0));
        assert_eq!(choose_candidate(&with(&[-0.2, f64::NAN, -0.1]), curv), Some(2));
        // none finite: the extremities (as ExtremitiesOrRefinedDistortion without distortions)
        assert_eq!(choose_candidate(&with(&NAN3), curv), Some(1));
        // never under the other criteria
        assert_eq!(choose_candidate(&with(&[0.90, 0.95, 0.99]), SelectionCriterion::Extremities), Some(1));
    }
}
