//! The whole matching pipeline behind one entry point: [`run`].
//!
//! Stages: validate -> sphere map (both meshes) -> HKS (both) -> SO(3) rotation candidates -> Horn-Schunck
//! registration per candidate (the one with the smallest final signal residual is kept) -> forward and
//! backward maps by nearest point on the registered spheres. Progress is reported through [`Progress`] as
//! `(stage, fraction)`; cancelling returns [`Error::Cancelled`]. The result depends only on the inputs and
//! the options: there is no hidden randomness and no dependence on thread scheduling.

use serde::{Deserialize, Serialize};

use crate::align::{self, AlignOptions, RotationCandidate};
use crate::clock::StageTimer;
use crate::hks::{HksOptions, HksSolver};
use crate::math::{Mat3, Real, Vec3};
use crate::mesh::validate;
use crate::nearest_point::{MeshLocator, SurfacePoint};
use crate::optical_flow::{self, GridKind, RegistrationOptions};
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

/// Where the Horn-Schunck iterations run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FlowDevice {
    /// GPU when an adapter exists, else CPU.
    #[default]
    Auto,
    /// GPU only (error when there is none).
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
    /// Flow device. Default `auto` (the CPU kernel where no GPU path is available).
    pub flow: FlowDevice,
    /// Image size per registration level, coarse to fine, pixels per side. Default `[16, 32, 64, 128]`.
    pub levels: Vec<usize>,
    /// Horn-Schunck smoothness alpha (normalised signal units per pixel). Default 0.5.
    pub alpha: f32,
    /// Flow solves per level (each followed by advection and re-sampling). Default 6.
    pub solves_per_level: usize,
    /// Eigenpairs for the heat kernel signature. Default 100 (METHOD.md's 200 change nothing at the default
    /// times: `exp(-lambda_100 t)` is below 1e-4 at t = 0.0075 on unit-area shapes, and the eigensolve takes
    /// about half as long).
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
    /// Number of coarse levels on which every rotation candidate is registered before the one with the
    /// smallest symmetric residual is kept and finished alone (0 or >= the number of levels = register every
    /// candidate at every level). Default 2.
    pub selection_levels: usize,
    /// How registration and alignment channels are made from the HKS. Default `log_hks`.
    pub channels: ChannelKind,
}

impl Default for MatchOptions {
    fn default() -> Self {
        let reg = RegistrationOptions::default();
        let al = AlignOptions::default();
        Self {
            grid: Grid::Cube,
            flow: FlowDevice::Auto,
            levels: reg.levels,
            alpha: reg.alpha[0],
            solves_per_level: reg.solves_per_level,
            hks_eigenpairs: 100,
            hks_times: vec![0.0625, 0.03, 0.015, 0.0075],
            align_channels: 3,
            bandwidth: al.bandwidth,
            max_candidates: al.max_candidates,
            alpha_per_level: Vec::new(),
            max_step: 3.0,
            symmetric: reg.symmetric,
            iterations: reg.iterations,
            channel_weights: Vec::new(),
            selection_levels: 2,
            channels: ChannelKind::default(),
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
        if self.align_channels == 0 {
            return bad("align_channels", "must be at least 1".into());
        }
        if self.max_candidates == 0 {
            return bad("max_candidates", "must be at least 1".into());
        }
        if self.alpha_per_level.iter().any(|a| !(a.is_finite() && *a > 0.0)) {
            return bad("alpha_per_level", "every value must be positive".into());
        }
        if !(self.max_step.is_finite() && self.max_step > 0.0) {
            return bad("max_step", format!("must be positive, got {}", self.max_step));
        }
        if self.iterations == 0 || self.iterations > 10_000 {
            return bad("iterations", "must be 1..=10000".into());
        }
        for row in &self.channel_weights {
            if row.len() != self.hks_times.len() || row.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || row.iter().all(|w| *w == 0.0) {
                return bad("channel_weights", "each row needs one non-negative weight per HKS time, not all zero".into());
            }
        }
        Ok(())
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
    /// Symmetric residual after the selection levels ([`MatchOptions::selection_levels`]); the candidate with
    /// the smallest one is kept (mean squared normalised signal difference, both directions).
    pub selection_score: f64,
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
    /// Index into `candidates` of the one kept.
    pub chosen: usize,
    /// The kept rotation (row-major), mapping the source sphere onto the target sphere.
    pub rotation: [[f64; 3]; 3],
    /// Map quality figures.
    pub bijectivity: Bijectivity,
    /// Where the flow ran: "cpu" or "gpu".
    pub flow_device: String,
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
    let pairs = solver.eigenpairs();
    let n = solver.vertex_count();
    let first = if kind == ChannelKind::LogNoConstant { 1 } else { 0 };
    times
        .iter()
        .map(|&t| {
            let mut h = vec![0.0; n];
            // exp(-(lambda_i - lambda_first) t): the common factor exp(-lambda_first t) only shifts the log
            // (or scales the linear HKS of both shapes alike up to their spectra) and would underflow.
            let l0 = if first < pairs.len() { pairs.values[first].max(0.0) } else { 0.0 };
            for i in first..pairs.len() {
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

/// A progress callback mapping a sub-task's fraction `f` to `offset + width * f` of `progress`.
fn progress_scaled<'p>(progress: &'p Progress<'p>, offset: f64, width: f64) -> impl Fn(&str, f64) -> bool + 'p {
    move |stage: &str, f: f64| progress.report(stage, offset + width * f).is_ok()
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
    let sphere = sphere_map(mesh, &SphereMapOptions::default(), progress)?;
    timer.mark("sphere");
    let hks_opts = HksOptions { k: options.hks_eigenpairs, times: options.hks_times.clone(), ..HksOptions::default() };
    let solver = HksSolver::new(mesh, &hks_opts, progress)?;
    let channels = hks_channels_with(&solver, &options.hks_times, options.channels);
    timer.mark("hks");
    Ok(PreparedShape {
        mesh: mesh.clone(),
        sphere: sphere.positions,
        sphere_diagnostics: sphere.diagnostics,
        channels,
        seconds: (timer.stages[0].1, timer.stages[1].1),
    })
}

/// Runs the whole pipeline from two meshes to dense maps: [`prepare`] both, then [`match_prepared`].
///
/// `source`, `target`: closed genus-zero manifold meshes (any units, any size; each is normalised internally).
///
/// # Errors
/// The validation error of either mesh, numerical failures, [`Error::Cancelled`] when `progress` cancels,
/// [`Error::InvalidOption`] for bad options, [`Error::Gpu`] for `flow: gpu` where no GPU path exists.
pub fn run(source: &TriMesh, target: &TriMesh, options: &MatchOptions, progress: &Progress) -> Result<MatchResult> {
    check_device(options)?;
    let src = prepare(source, options, progress)?;
    let tgt = prepare(target, options, progress)?;
    match_prepared(&src, &tgt, options, progress)
}

fn check_device(options: &MatchOptions) -> Result<()> {
    if options.flow == FlowDevice::Gpu {
        return Err(Error::Gpu("this build has no GPU flow path; use flow: auto or cpu".into()));
    }
    Ok(())
}

/// Matches two prepared shapes: rotation candidates, registration of each, maps from the best.
///
/// # Errors
/// Numerical failures, [`Error::Cancelled`], [`Error::InvalidOption`] for bad options or prepared shapes
/// whose channel counts differ.
pub fn match_prepared(src: &PreparedShape, tgt: &PreparedShape, options: &MatchOptions, progress: &Progress) -> Result<MatchResult> {
    options.check()?;
    check_device(options)?;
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
    let candidates = align::rotation_candidates_multi(
        &src.sphere,
        &source.faces,
        &src_align,
        &tgt.sphere,
        &target.faces,
        &tgt_align,
        &align_opts,
        progress,
    )?;
    timer.mark("rotational alignment");

    let reg_opts = options.registration_options();
    let nlev = reg_opts.levels.len();
    let coarse = if options.selection_levels == 0 || candidates.len() < 2 { nlev } else { options.selection_levels.min(nlev) };
    let rotated: Vec<Vec<Vec3>> = candidates.iter().map(|c| rotate(&src.sphere, c.rotation)).collect();
    let mut regs = Vec::with_capacity(candidates.len());
    for (ci, rot) in rotated.iter().enumerate() {
        let mut r = optical_flow::Registrar::new(rot, &source.faces, &src.channels, &tgt.sphere, &target.faces, &tgt.channels, &reg_opts)?;
        let sub = progress_scaled(progress, ci as f64 / candidates.len() as f64 * coarse as f64 / nlev as f64, coarse as f64 / nlev as f64 / candidates.len() as f64);
        for _ in 0..coarse {
            r.run_level(&Progress::new(&sub))?;
        }
        regs.push(r);
    }
    // selection: smallest symmetric residual after the coarse levels
    let scores: Vec<f64> = regs.iter().map(|r| r.symmetric_residual()).collect();
    let chosen = (0..scores.len())
        .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .ok_or_else(|| Error::InvalidOption { name: "max_candidates", message: "no rotation candidate".into() })?;
    let mut best = regs.swap_remove(chosen);
    let rest = 1.0 - coarse as f64 / nlev as f64;
    let sub = progress_scaled(progress, 1.0 - rest, rest);
    best.run_all(&Progress::new(&sub))?;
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
            residual,
            inverted,
            finished,
        });
    }
    let reg = best.finish();
    timer.mark("registration");

    progress.report("maps", 0.0)?;
    let tgt_locator = MeshLocator::try_new(&reg.tgt_positions, &target.faces)?;
    let (forward, forward_vertices) = nearest_maps(&reg.src_positions, &tgt_locator);
    progress.report("maps", 0.5)?;
    let src_locator = MeshLocator::try_new(&reg.src_positions, &source.faces)?;
    let (backward, backward_vertices) = nearest_maps(&reg.tgt_positions, &src_locator);
    progress.report("maps", 1.0)?;
    timer.mark("maps");
    stage_seconds.extend(timer.stages);

    let report = MatchReport {
        options: options.clone(),
        sizes: [(source.vertex_count(), source.face_count()), (target.vertex_count(), target.face_count())],
        stage_seconds,
        sphere: [src.sphere_diagnostics.clone(), tgt.sphere_diagnostics.clone()],
        chosen,
        rotation: rows(candidates[chosen].rotation),
        candidates: reports,
        bijectivity: bijectivity(source, &forward_vertices, &backward_vertices, target.vertex_count()),
        flow_device: "cpu".into(),
    };
    Ok(MatchResult {
        forward,
        forward_vertices,
        backward,
        backward_vertices,
        source_sphere: reg.src_positions,
        target_sphere: reg.tgt_positions,
        source_sphere_initial: rotate(&src.sphere, candidates[chosen].rotation),
        target_sphere_initial: tgt.sphere.clone(),
        report,
    })
}
