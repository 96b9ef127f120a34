//! The registration driver: sample both spheres into grids, solve the flow, advect the vertices, repeat
//! coarse to fine.

use super::cpu::bilinear;
use super::cube_map::{CubeMap, CubeProjection};
use super::equirect::Equirect;
use super::pyramid::{FlowProblem, ImageStack, SolveSettings};
use super::sampler::MeshSampler;
use crate::math::{triple, Real, Vec3};
pub use crate::sphere::count_inverted;
use crate::{Error, MeshError, Progress, Result};

/// Which grid the flow is computed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GridKind {
    /// Six extended cube faces ([`CubeMap`]), the seed's method (default).
    #[default]
    Cube,
    /// One equirectangular image ([`Equirect`]), the base method, kept for comparison.
    Equirect,
}

/// Options of [`register`]. Every field has a documented default ([`RegistrationOptions::default`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationOptions {
    /// Grid kind. Default [`GridKind::Cube`].
    pub grid: GridKind,
    /// Cube face parameterisation (cube grid only). Default [`CubeProjection::EquiAngular`].
    pub projection: CubeProjection,
    /// Image size per level, coarse to fine, in pixels per side: the extended cube face is `n x n`, the
    /// equirectangular image `equirect_aspect * n` wide and `n` high. Default `[16, 32, 64, 128]` (the base
    /// method's hierarchy).
    pub levels: Vec<usize>,
    /// Flow solves per level; each is followed by advection of the meshes and re-sampling. Default 6.
    pub solves_per_level: usize,
    /// Horn-Schunck smoothness `alpha` per level (last value repeats for further levels). The kernel solves
    /// `(J + alpha^2 I) w = alpha^2 wbar - b` (classic Horn-Schunck with the 4-neighbour mean `wbar`;
    /// channels are normalised to unit variance, gradients are per pixel). Default `[0.5]` for all levels.
    pub alpha: Vec<f32>,
    /// Jacobi iterations per warp. Default 50 (100 measured no better: each solve starts again from the
    /// advected meshes).
    pub iterations: usize,
    /// Warps (re-linearisations) per pyramid level inside one solve. Default 1 (2 measured no better).
    pub warps: usize,
    /// Levels of the image pyramid inside one solve (1 = solve at the level's size only). Default 2.
    pub pyramid_levels: usize,
    /// Jacobi relaxation factor in `(0, 1.2]` (1 = plain Jacobi). Over-relaxed Jacobi (unlike SOR) diverges:
    /// omega 1.5 blew the flow up to 4e7 px on a 6-face test, while 1.0 and 1.2 stayed bounded. Default 1.0.
    pub omega: f32,
    /// Cube margin beyond each face edge, as a fraction of the face width, in `[0, 0.45]`. Default 0.25.
    pub margin: Real,
    /// Width of the blend between neighbouring faces' flows around each face edge, fraction of the face
    /// width, in `[0, margin]` (0 = the owner face's flow alone). Default 0.1.
    pub blend: Real,
    /// Symmetric advection (source +V/2, target -V/2, as the seed and the base method) or one-sided (source
    /// +V, target fixed). Default true.
    pub symmetric: bool,
    /// Per-level channel weights (`channel_weights[level][k]`, non-negative; the last row repeats; empty =
    /// every channel weight 1). Channels are first normalised to zero mean and unit variance over both meshes
    /// together. Default empty.
    pub channel_weights: Vec<Vec<f64>>,
    /// Largest displacement of a vertex per solve, in multiples of its mean incident edge length on the
    /// sphere. Default 1.0.
    pub max_step: Real,
    /// Width / height of the equirectangular image. Default 1 (N x N, as the base method).
    pub equirect_aspect: usize,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        Self {
            grid: GridKind::Cube,
            projection: CubeProjection::EquiAngular,
            levels: vec![16, 32, 64, 128],
            solves_per_level: 6,
            alpha: vec![0.5],
            iterations: 50,
            warps: 1,
            pyramid_levels: 2,
            omega: 1.0,
            margin: 0.25,
            blend: 0.1,
            symmetric: true,
            channel_weights: Vec::new(),
            max_step: 1.0,
            equirect_aspect: 1,
        }
    }
}

/// Result of [`register`].
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Registered source sphere, #V_src unit vectors (same vertex order as the input).
    pub src_positions: Vec<Vec3>,
    /// Registered target sphere, #V_tgt unit vectors (moved only when symmetric).
    pub tgt_positions: Vec<Vec3>,
    /// Final mean squared signal difference: mean over source vertices and channels of
    /// `(s_k(v) - t_k(p_v))^2`, normalised channels, `t_k` interpolated on the registered target at the
    /// registered source position `p_v`.
    pub residual: f64,
    /// The same before registration.
    pub initial_residual: f64,
    /// The residual after each level.
    pub level_residuals: Vec<f64>,
    /// Inverted spherical triangles of the registered source (`(b - a) x (c - a) . a <= 0`).
    pub src_inverted: usize,
    /// Inverted spherical triangles of the registered target.
    pub tgt_inverted: usize,
    /// Inverted triangles of the inputs (source, target), for reference.
    pub input_inverted: (usize, usize),
    /// Vertex steps shortened by the fold guard (summed over solves and both meshes).
    pub limited_steps: usize,
}

/// A grid instance of one level.
#[derive(Debug, Clone, Copy)]
enum Grid {
    Cube(CubeMap),
    Equi(Equirect),
}

impl Grid {
    fn dims(&self) -> (usize, usize, usize) {
        match self {
            Grid::Cube(c) => (c.size, c.size, 6),
            Grid::Equi(e) => (e.width, e.height, 1),
        }
    }

    fn direction(&self, face: usize, x: Real, y: Real) -> Vec3 {
        match self {
            Grid::Cube(c) => c.pixel_direction(face, x, y),
            Grid::Equi(e) => e.pixel_direction(x, y),
        }
    }

    /// Tangent displacement at unit direction `d` from `flow` (faces x 2 x h x w, pixels).
    fn displacement(&self, flow: &[f32], d: Vec3, blend: Real) -> Vec3 {
        let (w, h, faces) = self.dims();
        let look = |face: usize, x: Real, y: Real| {
            let u = bilinear(flow, w as u32, h as u32, 2 * face, x as f32, y as f32) as Real;
            let v = bilinear(flow, w as u32, h as u32, 2 * face + 1, x as f32, y as f32) as Real;
            (u, v)
        };
        match self {
            Grid::Equi(e) => {
                let (x, y) = e.locate(d);
                let (u, v) = look(0, x, y);
                let (jx, jy) = e.jacobian(x, y);
                jx * u + jy * v
            }
            Grid::Cube(c) => {
                let mut acc = Vec3::ZERO;
                let mut wsum = 0.0;
                for face in 0..faces {
                    let wgt = c.blend_weight(face, d, blend);
                    if wgt <= 0.0 {
                        continue;
                    }
                    let Some((x, y)) = c.locate_on(face, d) else { continue };
                    let (u, v) = look(face, x, y);
                    let (jx, jy) = c.jacobian(face, x, y);
                    acc += (jx * u + jy * v) * wgt;
                    wsum += wgt;
                }
                if wsum > 0.0 {
                    acc / wsum
                } else {
                    Vec3::ZERO
                }
            }
        }
    }
}

/// Samples the closure `f(direction, out)` (unit direction, `channels` values written to `out`) at every
/// pixel centre of the 6 extended faces of `cube`: an image stack `[face][channel][y][x]`. Any point
/// location can be plugged in, e.g. [`MeshSampler::sample`] or `crate::nearest_point::MeshLocator`
/// (`nearest_point` + `interpolate`).
pub fn sample_cube(cube: &CubeMap, channels: usize, f: impl Fn(Vec3, &mut [f32])) -> ImageStack {
    sample_grid_with(&Grid::Cube(*cube), channels, f)
}

/// As [`sample_cube`] for an equirectangular grid (1 face).
pub fn sample_equirect(grid: &Equirect, channels: usize, f: impl Fn(Vec3, &mut [f32])) -> ImageStack {
    sample_grid_with(&Grid::Equi(*grid), channels, f)
}

fn sample_grid(grid: &Grid, sampler: &MeshSampler) -> ImageStack {
    match grid {
        Grid::Cube(c) => sampler.rasterize_cube(c),
        Grid::Equi(_) => sample_grid_with(grid, sampler.channels(), |d, out| sampler.sample(d, out)),
    }
}

fn sample_grid_with(grid: &Grid, nk: usize, sampler: impl Fn(Vec3, &mut [f32])) -> ImageStack {
    let (w, h, faces) = grid.dims();
    let npix = w * h;
    let mut data = vec![0.0f32; faces * nk * npix];
    let mut buf = vec![0.0f32; nk];
    for face in 0..faces {
        for y in 0..h {
            for x in 0..w {
                let d = grid.direction(face, x as Real, y as Real);
                sampler(d, &mut buf);
                for k in 0..nk {
                    data[(face * nk + k) * npix + y * w + x] = buf[k];
                }
            }
        }
    }
    ImageStack { width: w as u32, height: h as u32, faces: faces as u32, channels: nk as u32, data }
}

fn exp_map(p: Vec3, v: Vec3) -> Vec3 {
    let v = v - p * p.dot(v);
    let a = v.length();
    if a < 1e-300 {
        return p;
    }
    (p * a.cos() + v * (a.sin() / a)).normalize()
}

fn mean_edge_angles(positions: &[Vec3], faces: &[[usize; 3]]) -> Vec<Real> {
    let mut sum = vec![0.0; positions.len()];
    let mut cnt = vec![0u32; positions.len()];
    for f in faces {
        for c in 0..3 {
            let (a, b) = (f[c], f[(c + 1) % 3]);
            let ang = positions[a].angle_between(positions[b]);
            sum[a] += ang;
            sum[b] += ang;
            cnt[a] += 1;
            cnt[b] += 1;
        }
    }
    sum.iter().zip(&cnt).map(|(s, &c)| if c > 0 { s / c as Real } else { 0.0 }).collect()
}

/// Moves `positions` by `disp` (tangent vectors) with the step clamp and a fold guard: steps of vertices of
/// triangles that would become inverted are halved (up to 8 times) and then cancelled. Returns the number of
/// shortened vertex steps.
fn advect(positions: &mut [Vec3], faces: &[[usize; 3]], disp: &mut [Vec3], max_step: Real) -> usize {
    let edge = mean_edge_angles(positions, faces);
    for (v, d) in disp.iter_mut().enumerate() {
        let lim = max_step * edge[v];
        let l = d.length();
        if !l.is_finite() {
            *d = Vec3::ZERO;
        } else if l > lim {
            *d *= lim / l;
        }
    }
    let was_ok: Vec<bool> = faces.iter().map(|f| triple(positions[f[0]], positions[f[1]], positions[f[2]]) > 0.0).collect();
    let old: Vec<Vec3> = positions.to_vec();
    let mut scale = vec![1.0f64; positions.len()];
    let mut limited = 0usize;
    let mut new: Vec<Vec3> = old.iter().zip(disp.iter()).map(|(p, d)| exp_map(*p, *d)).collect();
    for round in 0..64 {
        let mut bad = false;
        let mut hit = vec![false; positions.len()];
        for (fi, f) in faces.iter().enumerate() {
            if was_ok[fi] && triple(new[f[0]], new[f[1]], new[f[2]]) <= 0.0 {
                bad = true;
                for &v in f {
                    hit[v] = true;
                }
            }
        }
        if !bad {
            positions.copy_from_slice(&new);
            return limited;
        }
        for (v, h) in hit.iter().enumerate() {
            if *h && scale[v] > 0.0 {
                scale[v] = if round < 8 { scale[v] * 0.5 } else { 0.0 };
                limited += 1;
                // only the shortened steps change
                new[v] = exp_map(old[v], disp[v] * scale[v]);
            }
        }
    }
    // unreachable in practice: keep the old positions
    positions.copy_from_slice(&old);
    limited
}

fn validate(name: &'static str, sphere: &[Vec3], faces: &[[usize; 3]], channels: &[Vec<f64>]) -> Result<()> {
    if sphere.is_empty() || faces.is_empty() {
        return Err(MeshError::Empty { vertices: sphere.len(), faces: faces.len() }.into());
    }
    for (v, p) in sphere.iter().enumerate() {
        if !p.is_finite() || p.length() < 1e-12 {
            return Err(MeshError::NonFinite { vertex: v }.into());
        }
    }
    for (fi, f) in faces.iter().enumerate() {
        for &i in f {
            if i >= sphere.len() {
                return Err(MeshError::IndexOutOfRange { face: fi, index: i, vertex_count: sphere.len() }.into());
            }
        }
    }
    for ch in channels {
        if ch.len() != sphere.len() {
            return Err(Error::InvalidOption { name, message: format!("a channel has {} values for {} vertices", ch.len(), sphere.len()) });
        }
        if ch.iter().any(|x| !x.is_finite()) {
            return Err(Error::InvalidOption { name, message: "a channel has non-finite values".into() });
        }
    }
    Ok(())
}

fn check_options(o: &RegistrationOptions, nk: usize) -> Result<()> {
    let bad = |name: &'static str, m: &str| Err(Error::InvalidOption { name, message: m.to_string() });
    if o.levels.is_empty() || o.levels.iter().any(|&n| !(4..=4096).contains(&n)) {
        return bad("levels", "need at least one level, each 4..=4096 pixels");
    }
    if o.alpha.is_empty() || o.alpha.iter().any(|a| !(a.is_finite() && *a > 0.0)) {
        return bad("alpha", "need at least one positive finite value");
    }
    if !(0.0..=0.45).contains(&o.margin) {
        return bad("margin", "must be in [0, 0.45]");
    }
    if !(0.0..=o.margin).contains(&o.blend) {
        return bad("blend", "must be in [0, margin]");
    }
    if !(o.omega > 0.0 && o.omega <= 1.2) {
        return bad("omega", "must be in (0, 1.2] (over-relaxed Jacobi diverges)");
    }
    if !(o.max_step.is_finite() && o.max_step > 0.0) {
        return bad("max_step", "must be positive");
    }
    if o.equirect_aspect == 0 || o.equirect_aspect > 4 {
        return bad("equirect_aspect", "must be 1..=4");
    }
    for row in &o.channel_weights {
        if row.len() != nk || row.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || row.iter().all(|w| *w == 0.0) {
            return bad("channel_weights", "each row needs one non-negative weight per channel, not all zero");
        }
    }
    Ok(())
}

/// Mean over source vertices and channels of the squared difference between the source signal and the
/// target signal interpolated at the source vertex position. The per-vertex terms are computed natively
/// on the thread pool and summed in vertex order, so the result does not depend on the threads.
fn residual(src_pos: &[Vec3], src_vals: &[Vec<f64>], tgt: &MeshSampler, offset: &[f64], scale: &[f64]) -> f64 {
    let nk = src_vals.len();
    if nk == 0 {
        return 0.0;
    }
    // `out[k]`: the squared difference of channel k at source vertex v; `buf`: scratch of nk values
    let per_vertex = |v: usize, out: &mut [f64], buf: &mut [f32]| {
        tgt.sample(src_pos[v], buf);
        for k in 0..nk {
            let s = (src_vals[k][v] - offset[k]) * scale[k];
            let d = s - buf[k] as f64;
            out[k] = d * d;
        }
    };
    // built here, before the threads need it
    tgt.build_locator_in_parallel();
    let mut terms = vec![0.0f64; src_pos.len() * nk];
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        terms.par_chunks_mut(nk).enumerate().for_each_init(|| vec![0.0f32; nk], |buf, (v, out)| per_vertex(v, out, buf));
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    {
        let mut buf = vec![0.0f32; nk];
        terms.chunks_mut(nk).enumerate().for_each(|(v, out)| per_vertex(v, out, &mut buf));
    }
    let mut acc = 0.0;
    for t in &terms {
        acc += t;
    }
    acc / (src_pos.len() * nk) as f64
}

/// A registration in progress, run level by level (so that a caller can register several starting
/// rotations at the coarse levels, compare them and finish only the best one). [`register`] is
/// `Registrar::new` + [`Registrar::run_level`] for every level + [`Registrar::finish`].
///
/// Each solve is split in two so that any flow backend (the CPU kernel, the GPU twin, awaited or not) can
/// run between: [`Registrar::next_problem`] samples both meshes into the grid, [`Registrar::apply_flow`]
/// advects them by the solved flow.
#[derive(Debug, Clone)]
pub struct Registrar<'a> {
    src_faces: &'a [[usize; 3]],
    tgt_faces: &'a [[usize; 3]],
    src_channels: &'a [Vec<f64>],
    tgt_channels: &'a [Vec<f64>],
    opts: RegistrationOptions,
    offset: Vec<f64>,
    scale: Vec<f64>,
    src_pos: Vec<Vec3>,
    tgt_pos: Vec<Vec3>,
    next_level: usize,
    /// Solves of `next_level` already applied.
    next_solve: usize,
    limited: usize,
    initial_residual: f64,
    level_residuals: Vec<f64>,
    input_inverted: (usize, usize),
}

impl<'a> Registrar<'a> {
    /// Validates the inputs (as [`register`]) and normalises the channels; no level is run yet.
    ///
    /// # Errors
    /// As [`register`] (except [`Error::Cancelled`]).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        src_sphere: &[Vec3],
        src_faces: &'a [[usize; 3]],
        src_channels: &'a [Vec<f64>],
        tgt_sphere: &[Vec3],
        tgt_faces: &'a [[usize; 3]],
        tgt_channels: &'a [Vec<f64>],
        opts: &RegistrationOptions,
    ) -> Result<Self> {
        validate("src_channels", src_sphere, src_faces, src_channels)?;
        validate("tgt_channels", tgt_sphere, tgt_faces, tgt_channels)?;
        if src_channels.len() != tgt_channels.len() || src_channels.is_empty() {
            return Err(Error::InvalidOption {
                name: "tgt_channels",
                message: format!("source has {} channels, target {} (need the same, at least 1)", src_channels.len(), tgt_channels.len()),
            });
        }
        let nk = src_channels.len();
        check_options(opts, nk)?;
        // normalise each channel over both meshes together (zero mean, unit variance)
        let mut offset = vec![0.0; nk];
        let mut scale = vec![0.0; nk];
        for k in 0..nk {
            let (mean, var) = crate::math::joint_mean_variance(&src_channels[k], &tgt_channels[k]);
            offset[k] = mean;
            scale[k] = if var > 1e-24 { 1.0 / var.sqrt() } else { 0.0 };
        }
        let src_pos: Vec<Vec3> = src_sphere.iter().map(|p| p.normalize()).collect();
        let tgt_pos: Vec<Vec3> = tgt_sphere.iter().map(|p| p.normalize()).collect();
        let input_inverted = (count_inverted(&src_pos, src_faces), count_inverted(&tgt_pos, tgt_faces));
        let mut r = Registrar {
            src_faces,
            tgt_faces,
            src_channels,
            tgt_channels,
            opts: opts.clone(),
            offset,
            scale,
            src_pos,
            tgt_pos,
            next_level: 0,
            next_solve: 0,
            limited: 0,
            initial_residual: 0.0,
            level_residuals: Vec::new(),
            input_inverted,
        };
        r.initial_residual = r.residual();
        Ok(r)
    }

    /// Number of levels of `options.levels` already run.
    pub fn levels_done(&self) -> usize {
        self.next_level
    }

    /// Number of levels in the options.
    pub fn level_count(&self) -> usize {
        self.opts.levels.len()
    }

    /// Current source positions (#V_s unit vectors).
    pub fn src_positions(&self) -> &[Vec3] {
        &self.src_pos
    }

    /// Current target positions (#V_t unit vectors).
    pub fn tgt_positions(&self) -> &[Vec3] {
        &self.tgt_pos
    }

    /// The current one-sided residual (see [`Registration::residual`]).
    pub fn residual(&self) -> f64 {
        let tgt = MeshSampler::new(&self.tgt_pos, self.tgt_faces, self.tgt_channels, &self.offset, &self.scale);
        residual(&self.src_pos, self.src_channels, &tgt, &self.offset, &self.scale)
    }

    /// The current symmetric residual: the mean of the source-against-target and target-against-source
    /// residuals (normalised channels, squared units). The two halves are computed natively side by side
    /// (each alone, so the same value).
    pub fn symmetric_residual(&self) -> f64 {
        let (forward, backward) = crate::parallel::both(
            || {
                let tgt = MeshSampler::new(&self.tgt_pos, self.tgt_faces, self.tgt_channels, &self.offset, &self.scale);
                residual(&self.src_pos, self.src_channels, &tgt, &self.offset, &self.scale)
            },
            || {
                let src = MeshSampler::new(&self.src_pos, self.src_faces, self.src_channels, &self.offset, &self.scale);
                residual(&self.tgt_pos, self.tgt_channels, &src, &self.offset, &self.scale)
            },
        );
        0.5 * (forward + backward)
    }

    /// The grid, channel weights and solve settings of level `li`.
    fn level_setup(&self, li: usize) -> (Grid, Vec<f32>, SolveSettings) {
        let opts = &self.opts;
        let n = opts.levels[li];
        let nk = self.src_channels.len();
        let grid = match opts.grid {
            GridKind::Cube => Grid::Cube(CubeMap::new(n, opts.margin, opts.projection)),
            GridKind::Equirect => Grid::Equi(Equirect::new(n * opts.equirect_aspect, n)),
        };
        let alpha = opts.alpha[li.min(opts.alpha.len() - 1)];
        let weights: Vec<f32> = if opts.channel_weights.is_empty() {
            vec![1.0; nk]
        } else {
            opts.channel_weights[li.min(opts.channel_weights.len() - 1)].iter().map(|&w| w as f32).collect()
        };
        let settings = SolveSettings {
            alpha2: alpha * alpha,
            omega: opts.omega,
            iterations: opts.iterations,
            warps: opts.warps,
            pyramid_levels: opts.pyramid_levels,
            warp_split: if opts.symmetric { 0.5 } else { 0.0 },
        };
        (grid, weights, settings)
    }

    /// Number of flow solves of all levels together (`levels x solves_per_level`, at least 1).
    fn total_solves(&self) -> usize {
        (self.opts.levels.len() * self.opts.solves_per_level).max(1)
    }

    /// Whether every level has run.
    pub fn is_done(&self) -> bool {
        self.next_level >= self.opts.levels.len()
    }

    /// The next flow solve's inputs: both meshes sampled at their current positions on the current level's
    /// grid, the level's channel weights and solve settings; `None` when every level has run. Solve it with
    /// any flow backend ([`FlowProblem::solve_cpu`], or the GPU twin `optical_flow::gpu::solve_flow_gpu`)
    /// and hand the flow to [`Self::apply_flow`]. Calling it again before `apply_flow` gives the same
    /// problem. Progress: stage `"optical_flow"`, fraction = solves done / all solves of all levels. (With
    /// `solves_per_level` 0 the remaining levels complete here without a solve.)
    ///
    /// # Errors
    /// [`Error::Cancelled`] when `progress` cancels.
    pub fn next_problem(&mut self, progress: &Progress) -> Result<Option<FlowProblem>> {
        // With no solves per level, the levels complete without moving anything.
        while self.opts.solves_per_level == 0 && !self.is_done() {
            self.next_level += 1;
            let r = self.residual();
            self.level_residuals.push(r);
        }
        if self.is_done() {
            return Ok(None);
        }
        let li = self.next_level;
        let solves = self.opts.solves_per_level;
        progress.report("optical_flow", (li * solves + self.next_solve) as f64 / self.total_solves() as f64)?;
        let (grid, weights, settings) = self.level_setup(li);
        // the two meshes are sampled independently: natively side by side
        let (img0, img1) = crate::parallel::both(
            || sample_grid(&grid, &MeshSampler::new(&self.src_pos, self.src_faces, self.src_channels, &self.offset, &self.scale)),
            || sample_grid(&grid, &MeshSampler::new(&self.tgt_pos, self.tgt_faces, self.tgt_channels, &self.offset, &self.scale)),
        );
        Ok(Some(FlowProblem { img0, img1, weights, settings }))
    }

    /// Applies the flow of the problem [`Self::next_problem`] gave (faces x 2 x height x width, pixels):
    /// each vertex moves by the flow at its direction (symmetric: source +V/2, target -V/2), with the step
    /// clamp and the fold guard. When this was the level's last solve, the level is complete: returns
    /// `Some(residual after the level)` (and reports its progress), else `None`.
    ///
    /// # Errors
    /// [`Error::InvalidOption`] (`flow`) when every level has already run or `flow` has the wrong length;
    /// [`Error::Cancelled`] when `progress` cancels at the end of a level.
    pub fn apply_flow(&mut self, flow: &[f32], progress: &Progress) -> Result<Option<f64>> {
        if self.is_done() {
            return Err(Error::InvalidOption { name: "flow", message: "every level of the registration has already run".into() });
        }
        let li = self.next_level;
        let (grid, _, _) = self.level_setup(li);
        let (w, h, faces) = grid.dims();
        if flow.len() != 2 * w * h * faces {
            return Err(Error::InvalidOption {
                name: "flow",
                message: format!("has {} values, level {li} ({faces} faces of {w} x {h}) needs {}", flow.len(), 2 * w * h * faces),
            });
        }
        let opts = &self.opts;
        let share = if opts.symmetric { 0.5 } else { 1.0 };
        let (src_pos, src_faces, tgt_pos, tgt_faces) = (&mut self.src_pos, self.src_faces, &mut self.tgt_pos, self.tgt_faces);
        let grid = &grid;
        // the two meshes move independently: natively on two threads
        let (src_limited, tgt_limited) = crate::parallel::both(
            || {
                let mut ds = displacements(grid, flow, src_pos, opts.blend, share);
                advect(src_pos, src_faces, &mut ds, opts.max_step)
            },
            || {
                if !opts.symmetric {
                    return 0;
                }
                let mut dt = displacements(grid, flow, tgt_pos, opts.blend, -share);
                advect(tgt_pos, tgt_faces, &mut dt, opts.max_step)
            },
        );
        self.limited += src_limited + tgt_limited;
        self.next_solve += 1;
        if self.next_solve < opts.solves_per_level {
            return Ok(None);
        }
        self.next_solve = 0;
        self.next_level += 1;
        progress.report("optical_flow", (self.next_level * opts.solves_per_level) as f64 / self.total_solves() as f64)?;
        let r = self.residual();
        self.level_residuals.push(r);
        Ok(Some(r))
    }

    /// Runs the next level (all its solves) with the CPU kernel and returns the residual after it:
    /// [`Self::next_problem`], [`FlowProblem::solve_cpu`], [`Self::apply_flow`] until the level is complete.
    /// Progress: stage `"optical_flow"`, fraction = solves done / all solves of all levels. Does nothing
    /// (returns the current residual) when every level has run.
    ///
    /// # Errors
    /// [`Error::Cancelled`] when `progress` cancels.
    pub fn run_level(&mut self, progress: &Progress) -> Result<f64> {
        let level = self.next_level;
        while self.next_level == level {
            let Some(problem) = self.next_problem(progress)? else { break };
            if let Some(r) = self.apply_flow(&problem.solve_cpu(), progress)? {
                return Ok(r);
            }
        }
        Ok(self.level_residuals.last().copied().unwrap_or(self.initial_residual))
    }

    /// Runs every remaining level.
    ///
    /// # Errors
    /// [`Error::Cancelled`] when `progress` cancels.
    pub fn run_all(&mut self, progress: &Progress) -> Result<()> {
        while self.next_level < self.opts.levels.len() {
            self.run_level(progress)?;
        }
        Ok(())
    }

    /// The result so far (normally called after every level has run).
    pub fn finish(self) -> Registration {
        let residual = *self.level_residuals.last().unwrap_or(&self.initial_residual);
        Registration {
            src_inverted: count_inverted(&self.src_pos, self.src_faces),
            tgt_inverted: count_inverted(&self.tgt_pos, self.tgt_faces),
            src_positions: self.src_pos,
            tgt_positions: self.tgt_pos,
            residual,
            initial_residual: self.initial_residual,
            level_residuals: self.level_residuals,
            input_inverted: self.input_inverted,
            limited_steps: self.limited,
        }
    }
}

fn displacements(grid: &Grid, flow: &[f32], pos: &[Vec3], blend: Real, share: Real) -> Vec<Vec3> {
    #[cfg(all(feature = "parallel", not(target_arch = "wasm32")))]
    {
        use rayon::prelude::*;
        pos.par_iter().map(|p| grid.displacement(flow, *p, blend) * share).collect()
    }
    #[cfg(not(all(feature = "parallel", not(target_arch = "wasm32"))))]
    {
        pos.iter().map(|p| grid.displacement(flow, *p, blend) * share).collect()
    }
}

/// Non-rigid registration of two spherical meshes by Horn-Schunck optical flow on a cube map (or an
/// equirectangular grid).
///
/// Inputs: `src_sphere` #V_s and `tgt_sphere` #V_t vertex positions on (or near: they are normalised) the
/// unit sphere, rotationally aligned; `src_faces`, `tgt_faces` CCW outward triangles; `src_channels[k]`,
/// `tgt_channels[k]` one value per vertex of channel `k` (e.g. HKS at time `t_k`), same channel count on both.
/// For each level `n` in `opts.levels` and each of `opts.solves_per_level` solves: both meshes are sampled
/// into the grid (ray-cast point location + barycentric interpolation), the multi-channel Horn-Schunck flow
/// is solved per face coarse to fine with warping, each vertex is moved by the flow at its direction
/// converted to a tangent vector (blended across face edges), then mapped back to the sphere with the
/// exponential map; symmetric: source +V/2, target -V/2. Level by level: [`Registrar`].
///
/// Progress: stage `"optical_flow"`, fraction = solves done / total.
///
/// # Errors
/// [`MeshError`] for empty meshes, bad indices or non-finite / zero positions; [`Error::InvalidOption`] for
/// channel lengths or counts that do not match, non-finite channel values or invalid options;
/// [`Error::Cancelled`] when `progress` cancels.
#[allow(clippy::too_many_arguments)]
pub fn register(
    src_sphere: &[Vec3],
    src_faces: &[[usize; 3]],
    src_channels: &[Vec<f64>],
    tgt_sphere: &[Vec3],
    tgt_faces: &[[usize; 3]],
    tgt_channels: &[Vec<f64>],
    opts: &RegistrationOptions,
    progress: &Progress,
) -> Result<Registration> {
    let mut r = Registrar::new(src_sphere, src_faces, src_channels, tgt_sphere, tgt_faces, tgt_channels, opts)?;
    progress.report("optical_flow", 0.0)?;
    r.run_all(progress)?;
    Ok(r.finish())
}
