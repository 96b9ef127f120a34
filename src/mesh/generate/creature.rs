//! A four-legged creature (torso, neck, head with snout and ears, four two-segment legs with paws, a
//! two-segment tail) as a smooth union of round cones, its skeleton, and linear-blend-skinned poses.
//!
//! Coordinates: `+x` forward (towards the head), `+y` up, `+z` the creature's left; the paws stand on
//! `y ~ 0`. With the default parameters the creature is about 1.6 units long (nose to tail tip) and 1.1
//! units tall (to the ear tips).

use super::extract::{collapse_short_edges, marching_tetrahedra, relax, Grid};
use super::sdf::{round_cone, smooth_min};
use crate::math::{Mat3, Real, Vec3};
use crate::mesh::TriMesh;

/// Shape of the creature (lengths in model units). Every default is listed on its field.
#[derive(Debug, Clone, PartialEq)]
pub struct CreatureParams {
    /// Distance along `x` between the shoulder and hip joints. Default 0.9.
    pub body_length: Real,
    /// Radius of the chest. Default 0.17.
    pub chest_radius: Real,
    /// Radius of the hindquarters. Default 0.15.
    pub hip_radius: Real,
    /// Height of the shoulder and hip joints above the paw soles. Default 0.5.
    pub leg_length: Real,
    /// Radius of the upper leg at the knee; the top is 1.25x, the lower leg tapers to 0.8x. Default 0.062.
    pub leg_radius: Real,
    /// Half the lateral (`z`) distance between the left and right legs. Default 0.11.
    pub leg_spacing: Real,
    /// Length of the neck. Default 0.3.
    pub neck_length: Real,
    /// Radius of the neck at the head end (1.25x at the body). Default 0.075.
    pub neck_radius: Real,
    /// Radius of the skull. Default 0.11.
    pub head_radius: Real,
    /// Length of the snout beyond the skull centre. Default 0.16.
    pub snout_length: Real,
    /// Length of the ears; 0 for no ears. Default 0.09.
    pub ear_length: Real,
    /// Length of the tail (two equal segments). Default 0.45.
    pub tail_length: Real,
    /// Radius of the tail at its base (tapers to 0.7x). Default 0.05.
    pub tail_radius: Real,
    /// Smooth-union blend radius between parts. Default 0.06.
    pub blend: Real,
    /// Distance from a bone's parts over which its skinning weight falls from 1 to 0. Default 0.15.
    pub skin_falloff: Real,
    /// Edges shorter than `collapse_ratio * cell size` are collapsed after extraction. Default 0.6.
    pub collapse_ratio: Real,
    /// Sweeps of tangential relaxation after extraction. Default 8.
    pub relax_iterations: usize,
}

impl Default for CreatureParams {
    fn default() -> Self {
        Self {
            body_length: 0.9,
            chest_radius: 0.17,
            hip_radius: 0.15,
            leg_length: 0.5,
            leg_radius: 0.062,
            leg_spacing: 0.11,
            neck_length: 0.3,
            neck_radius: 0.075,
            head_radius: 0.11,
            snout_length: 0.16,
            ear_length: 0.09,
            tail_length: 0.45,
            tail_radius: 0.05,
            blend: 0.06,
            skin_falloff: 0.15,
            collapse_ratio: 0.6,
            relax_iterations: 8,
        }
    }
}

/// One leg's joint angles (radians).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegPose {
    /// Rotation of the whole leg about the lateral axis at the shoulder / hip; positive moves the paw
    /// forward (`+x`).
    pub swing: Real,
    /// Rotation of the whole leg about the `x` axis; positive moves the paw away from the midline.
    pub spread: Real,
    /// Rotation of the lower leg about the lateral axis at the knee; positive moves the paw forward.
    pub knee: Real,
}

/// Joint angles of the creature (radians). `Pose::default()` is the rest pose (identity).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Rigid rotation of the whole creature about the lateral axis through the hip joints; positive lifts
    /// the front.
    pub body_pitch: Real,
    /// Neck rotation at its base: positive lifts the head.
    pub neck_pitch: Real,
    /// Neck rotation at its base about the vertical: positive turns towards the creature's left (`+z`).
    pub neck_yaw: Real,
    /// Head rotation at the top of the neck: positive lifts the snout.
    pub head_pitch: Real,
    /// Head rotation at the top of the neck: positive turns left.
    pub head_yaw: Real,
    /// Legs: front-left, front-right, hind-left, hind-right.
    pub legs: [LegPose; 4],
    /// Tail rotation at each of its two joints: positive raises the tail.
    pub tail_pitch: Real,
    /// Tail rotation at each of its two joints: positive swings the tip towards `+z`.
    pub tail_yaw: Real,
}

impl Pose {
    /// The rest pose (all angles zero).
    pub fn rest() -> Pose {
        Pose::default()
    }

    /// Mid-stride: diagonal legs forward and back with bent knees, head turned left and lowered a little,
    /// tail raised and swung. Largest joint angle 0.5 rad.
    pub fn walk() -> Pose {
        Pose {
            neck_pitch: -0.15,
            neck_yaw: 0.35,
            head_yaw: 0.25,
            head_pitch: 0.1,
            legs: [
                LegPose { swing: 0.4, spread: 0.0, knee: -0.45 },
                LegPose { swing: -0.3, spread: 0.0, knee: 0.0 },
                LegPose { swing: -0.3, spread: 0.0, knee: 0.1 },
                LegPose { swing: 0.35, spread: 0.0, knee: -0.5 },
            ],
            tail_pitch: 0.3,
            tail_yaw: 0.35,
            ..Pose::default()
        }
    }

    /// Sitting up: front lifted, hind legs folded forward and spread, front legs kept near vertical, head
    /// looking right, tail lowered. Largest joint angle 0.65 rad.
    pub fn sit() -> Pose {
        Pose {
            body_pitch: 0.35,
            neck_pitch: -0.25,
            neck_yaw: -0.3,
            head_pitch: -0.1,
            head_yaw: -0.3,
            legs: [
                LegPose { swing: -0.3, spread: 0.0, knee: 0.0 },
                LegPose { swing: -0.4, spread: 0.05, knee: 0.1 },
                LegPose { swing: 0.45, spread: 0.15, knee: -0.65 },
                LegPose { swing: 0.45, spread: 0.15, knee: -0.65 },
            ],
            tail_pitch: -0.25,
            tail_yaw: -0.15,
        }
    }
}

/// A rigid part of the surface attached to one bone.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Part {
    a: Vec3,
    b: Vec3,
    ra: Real,
    rb: Real,
    bone: usize,
}

/// A bone: its parent and the joint it rotates about (rest position).
#[derive(Debug, Clone, Copy)]
struct Bone {
    parent: Option<usize>,
    joint: Vec3,
}

/// Bone numbers.
const TORSO: usize = 0;
const NECK: usize = 1;
const HEAD: usize = 2;
const UPPER: [usize; 4] = [3, 4, 5, 6];
const LOWER: [usize; 4] = [7, 8, 9, 10];
const TAIL_BASE: usize = 11;
const TAIL_TIP: usize = 12;
const BONES: usize = 13;

/// The creature's rest skeleton and surface parts.
pub(crate) struct Skeleton {
    bones: Vec<Bone>,
    parts: Vec<Part>,
    blend: Real,
}

fn xy(x: Real, y: Real) -> Vec3 {
    Vec3::new(x, y, 0.0)
}

impl Skeleton {
    pub(crate) fn new(p: &CreatureParams) -> Skeleton {
        let pos = |v: Real, d: Real| if v.is_finite() && v > 0.0 { v } else { d };
        let d = CreatureParams::default();
        let body_length = pos(p.body_length, d.body_length);
        let chest = pos(p.chest_radius, d.chest_radius);
        let hip = pos(p.hip_radius, d.hip_radius);
        let leg_len = pos(p.leg_length, d.leg_length);
        let leg_r = pos(p.leg_radius, d.leg_radius);
        let spacing = pos(p.leg_spacing, d.leg_spacing);
        let neck_len = pos(p.neck_length, d.neck_length);
        let neck_r = pos(p.neck_radius, d.neck_radius);
        let head_r = pos(p.head_radius, d.head_radius);
        let snout = pos(p.snout_length, d.snout_length);
        let ear = if p.ear_length.is_finite() && p.ear_length > 0.0 { p.ear_length } else { 0.0 };
        let tail_len = pos(p.tail_length, d.tail_length);
        let tail_r = pos(p.tail_radius, d.tail_radius);
        let blend = if p.blend.is_finite() && p.blend >= 0.0 { p.blend } else { d.blend };

        let body_y = leg_len + 0.05;
        let xs = 0.5 * body_length;
        let xh = -0.5 * body_length;
        let mut bones = vec![Bone { parent: None, joint: Vec3::ZERO }; BONES];
        let mut parts = Vec::new();
        let mut part = |a: Vec3, b: Vec3, ra: Real, rb: Real, bone: usize| parts.push(Part { a, b, ra, rb, bone });

        // Torso: chest to hindquarters.
        bones[TORSO] = Bone { parent: None, joint: xy(xh, body_y - 0.08) };
        part(xy(xs - 0.2 * body_length, body_y + 0.02), xy(xh + 0.15 * body_length, body_y), chest, hip, TORSO);
        // Neck and head.
        let n0 = xy(xs + 0.02, body_y + 0.08);
        let dir = Vec3::new(0.55, 0.83, 0.0).normalize();
        let n1 = n0 + dir * neck_len;
        bones[NECK] = Bone { parent: Some(TORSO), joint: n0 };
        part(n0 - dir * 0.05, n1, 1.25 * neck_r, neck_r, NECK);
        bones[HEAD] = Bone { parent: Some(NECK), joint: n1 };
        let skull = n1 + xy(0.04, 0.05);
        part(skull, skull, head_r, head_r, HEAD);
        part(skull + xy(0.03, -0.02), skull + xy(snout, -0.06), 0.72 * head_r, 0.45 * head_r, HEAD);
        if ear > 0.0 {
            for side in [1.0, -1.0] {
                let base = skull + Vec3::new(-0.03, 0.06, side * 0.055);
                let tip = base + Vec3::new(-0.025, ear, side * 0.025);
                part(base, tip, 0.4 * head_r, 0.32 * head_r, HEAD);
            }
        }
        // Legs: front-left, front-right, hind-left, hind-right.
        for (l, &(x, z)) in [(xs, spacing), (xs, -spacing), (xh, spacing), (xh, -spacing)].iter().enumerate() {
            let hind = l >= 2;
            let top = Vec3::new(x, body_y - 0.08, z);
            let knee = Vec3::new(x + if hind { -0.07 } else { 0.02 }, 0.5 * (body_y - 0.08) + 0.02, z);
            let ankle = Vec3::new(x + if hind { -0.02 } else { 0.0 }, 0.8 * leg_r, z);
            bones[UPPER[l]] = Bone { parent: Some(TORSO), joint: top };
            bones[LOWER[l]] = Bone { parent: Some(UPPER[l]), joint: knee };
            part(top, knee, 1.25 * leg_r, leg_r, UPPER[l]);
            part(knee, ankle, leg_r, 0.8 * leg_r, LOWER[l]);
            part(ankle, ankle + Vec3::new(0.06, -0.005, 0.0), 0.8 * leg_r, 0.75 * leg_r, LOWER[l]);
        }
        // Tail.
        let t0 = xy(xh - 0.1, body_y + 0.06);
        let t1 = t0 + Vec3::new(-0.85, 0.53, 0.0).normalize() * (0.5 * tail_len);
        let t2 = t1 + Vec3::new(-0.96, 0.28, 0.0).normalize() * (0.5 * tail_len);
        bones[TAIL_BASE] = Bone { parent: Some(TORSO), joint: t0 };
        bones[TAIL_TIP] = Bone { parent: Some(TAIL_BASE), joint: t1 };
        part(t0 + xy(0.08, 0.0), t1, tail_r, 0.85 * tail_r, TAIL_BASE);
        part(t1, t2, 0.85 * tail_r, 0.7 * tail_r, TAIL_TIP);
        Skeleton { bones, parts, blend }
    }

    /// Signed distance (approximately; exact far from blends) to the creature's surface, negative inside.
    pub(crate) fn sdf(&self, p: Vec3) -> Real {
        let mut d = Real::INFINITY;
        for (i, q) in self.parts.iter().enumerate() {
            let v = round_cone(p, q.a, q.b, q.ra, q.rb);
            d = if i == 0 { v } else { smooth_min(d, v, self.blend) };
        }
        d
    }

    /// Bounding box of the parts. The blended surface may bulge out of it by up to `blend / 4` per smooth
    /// union (`build` pads the grid for it).
    pub(crate) fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(Real::INFINITY);
        let mut hi = Vec3::splat(Real::NEG_INFINITY);
        for q in &self.parts {
            lo = lo.min(q.a - Vec3::splat(q.ra)).min(q.b - Vec3::splat(q.rb));
            hi = hi.max(q.a + Vec3::splat(q.ra)).max(q.b + Vec3::splat(q.rb));
        }
        (lo, hi)
    }

    /// Distance from `p` to the parts of every bone (0 inside), #bones.
    fn bone_distances(&self, p: Vec3) -> [Real; BONES] {
        let mut d = [Real::INFINITY; BONES];
        for q in &self.parts {
            let v = round_cone(p, q.a, q.b, q.ra, q.rb).max(0.0);
            d[q.bone] = d[q.bone].min(v);
        }
        d
    }

    /// Skinning weights at rest position `p`, #bones, summing to 1, continuous in `p`.
    ///
    /// With `d_b` the distance from `p` to bone `b`'s parts and `d_min` the smallest of them, bone `b`
    /// gets `S((d_b - d_min) / falloff) * min_c S(1 + (d_c - d_b) / (0.4 falloff))` where
    /// `S(t) = 1 - smoothstep(clamp(t, 0, 1))` in the first factor and `smoothstep(clamp(t, 0, 1))` in
    /// the second, and `c` runs over the bones that are neither `b`'s parent nor its child. The second
    /// factor removes a bone's influence where an unrelated bone (the other leg, the tail next to a thigh)
    /// is nearer by more than `0.4 falloff`, so that siblings barely pull on each other.
    fn weights(&self, p: Vec3, falloff: Real) -> [Real; BONES] {
        let d = self.bone_distances(p);
        let d_min = d.iter().copied().fold(Real::INFINITY, Real::min);
        let smooth = |t: Real| {
            let t = t.clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        };
        let narrow = 0.4 * falloff;
        let mut w = [0.0; BONES];
        let mut total = 0.0;
        for b in 0..BONES {
            let mut wb = 1.0 - smooth((d[b] - d_min) / falloff);
            if wb <= 0.0 {
                continue;
            }
            for c in 0..BONES {
                let related =
                    c == b || self.bones[b].parent == Some(c) || self.bones[c].parent == Some(b);
                if !related {
                    wb = wb.min(smooth(1.0 + (d[c] - d[b]) / narrow));
                }
            }
            w[b] = wb;
            total += wb;
        }
        if total > 0.0 {
            for x in w.iter_mut() {
                *x /= total;
            }
        } else {
            w[TORSO] = 1.0;
        }
        w
    }
}

/// A rigid motion `x -> r * x + t`.
#[derive(Debug, Clone, Copy)]
struct Rigid {
    r: Mat3,
    t: Vec3,
}

impl Rigid {
    const IDENTITY: Rigid = Rigid { r: Mat3::IDENTITY, t: Vec3::ZERO };
    /// Rotation `r` about the point `c`.
    fn about(c: Vec3, r: Mat3) -> Rigid {
        Rigid { r, t: c - r * c }
    }
    fn then_after(self, inner: Rigid) -> Rigid {
        // self o inner
        Rigid { r: self.r * inner.r, t: self.r * inner.t + self.t }
    }
    fn apply(&self, x: Vec3) -> Vec3 {
        self.r * x + self.t
    }
}

fn bone_transforms(skel: &Skeleton, pose: &Pose) -> [Rigid; BONES] {
    let fin = |a: Real| if a.is_finite() { a } else { 0.0 };
    let mut local = [Rigid::IDENTITY; BONES];
    let j = |b: usize| skel.bones[b].joint;
    local[TORSO] = Rigid::about(j(TORSO), Mat3::from_rotation_z(fin(pose.body_pitch)));
    local[NECK] = Rigid::about(
        j(NECK),
        Mat3::from_rotation_y(-fin(pose.neck_yaw)) * Mat3::from_rotation_z(fin(pose.neck_pitch)),
    );
    local[HEAD] = Rigid::about(
        j(HEAD),
        Mat3::from_rotation_y(-fin(pose.head_yaw)) * Mat3::from_rotation_z(fin(pose.head_pitch)),
    );
    for l in 0..4 {
        let lp = pose.legs[l];
        let side = if l % 2 == 0 { -1.0 } else { 1.0 }; // left legs spread towards +z
        local[UPPER[l]] = Rigid::about(
            j(UPPER[l]),
            Mat3::from_rotation_z(fin(lp.swing)) * Mat3::from_rotation_x(side * fin(lp.spread)),
        );
        local[LOWER[l]] = Rigid::about(j(LOWER[l]), Mat3::from_rotation_z(fin(lp.knee)));
    }
    let tail = Mat3::from_rotation_y(fin(pose.tail_yaw)) * Mat3::from_rotation_z(-fin(pose.tail_pitch));
    local[TAIL_BASE] = Rigid::about(j(TAIL_BASE), tail);
    local[TAIL_TIP] = Rigid::about(j(TAIL_TIP), tail);
    let mut world = [Rigid::IDENTITY; BONES];
    for b in 0..BONES {
        // Parents come before children in the bone numbering.
        world[b] = match skel.bones[b].parent {
            Some(p) => world[p].then_after(local[b]),
            None => local[b],
        };
    }
    world
}

/// Fixed sub-cell grid shift used by [`creature`] so that grid nodes avoid the symmetry plane `z = 0`
/// and other special positions (fractions of a cell).
const DEFAULT_OFFSET: Vec3 = Vec3::new(0.3137, 0.2641, 0.1429);

pub(crate) fn build(params: &CreatureParams, resolution: usize, offset: Vec3) -> TriMesh {
    let skel = Skeleton::new(params);
    let f = |p: Vec3| skel.sdf(p);
    let (lo, hi) = skel.bounds();
    let res = resolution.clamp(8, 400);
    // The smooth union bulges out of the parts' box by up to blend / 4 per blend; the grid's own margin is
    // 2 cells, which is enough at coarse resolutions but not at fine ones (at 400 the paws were cut open).
    // Pad by the shortfall only, so that grids (and meshes) of coarse resolutions stay as they were.
    let h = (hi - lo).max_element().max(1e-9) / res as Real;
    let pad = (0.5 * skel.blend - 2.0 * h).max(0.0);
    let grid = Grid::covering(lo - Vec3::splat(pad), hi + Vec3::splat(pad), res, offset);
    let eps = 1e-4 * grid.h;
    let raw = marching_tetrahedra(&f, &grid);
    let ratio = if params.collapse_ratio.is_finite() { params.collapse_ratio.clamp(0.0, 0.9) } else { 0.6 };
    let mut mesh = if ratio > 0.0 { collapse_short_edges(&raw, &f, ratio * grid.h, eps) } else { raw };
    relax(&mut mesh, &f, params.relax_iterations.min(100), 0.5, eps);
    mesh
}

/// The creature's rest shape: a closed genus-zero triangle mesh, CCW outward.
///
/// `resolution`: grid cells along the longest axis (clamped to 8..=400); the shape is extracted by
/// marching tetrahedra, edges shorter than `collapse_ratio` cells are collapsed and the vertices relaxed
/// tangentially. With the default parameters the vertex count grows like `0.8 * resolution^2`: 1 238 at 40,
/// 2 525 at 56, 3 292 at 64, 4 157 at 72, 8 200 at 100, 32 424 at 200 and 127 867 at 400 (measured
/// 2026-12-14; all closed and valid, 400 was open before the grid padding of `build`). Resolutions 40, 56 and
/// 72 are tested (`tests/generate.rs`) to give valid closed genus-zero meshes without degenerate faces;
/// thin parts (ears, tail tip) need about 1.3 cells of radius, so stay at 40 or above.
pub fn creature(params: &CreatureParams, resolution: usize) -> TriMesh {
    build(params, resolution, DEFAULT_OFFSET)
}

/// The same creature extracted on another grid: `resolution_other` cells along the longest axis and a
/// sub-cell grid shift drawn from `jitter_seed` (splitmix64), so connectivity differs from [`creature`]
/// while the surface is the same up to discretisation. Pass the result to [`pose`] like a rest shape.
pub fn remeshed(params: &CreatureParams, resolution_other: usize, jitter_seed: u64) -> TriMesh {
    let mut s = jitter_seed;
    let mut unit = || (splitmix64(&mut s) >> 11) as Real / (1u64 << 53) as Real;
    let offset = Vec3::new(unit(), unit(), unit());
    build(params, resolution_other, offset)
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Poses a rest shape of the creature: linear-blend skinning with smooth weights computed from each rest
/// vertex's distance to the parts of each bone (see [`CreatureParams::skin_falloff`]). The result has the
/// same faces as `rest` and vertex `i` moves with rest vertex `i`; the deformation is a function of the
/// rest position only, so poses of [`remeshed`] shapes match poses of [`creature`] shapes.
///
/// `rest`: #V positions (any mesh in the creature's rest frame); `params`: the parameters `rest` was made
/// with; `pose`: joint angles (non-finite angles count as 0). `Pose::rest()` returns `rest` unchanged (up to
/// rounding).
pub fn pose(rest: &TriMesh, params: &CreatureParams, pose: &Pose) -> TriMesh {
    let skel = Skeleton::new(params);
    let falloff = if params.skin_falloff.is_finite() && params.skin_falloff > 0.0 { params.skin_falloff } else { 0.15 };
    let world = bone_transforms(&skel, pose);
    let positions = rest
        .positions
        .iter()
        .map(|&x| {
            if !x.is_finite() {
                return x;
            }
            let w = skel.weights(x, falloff);
            let mut y = Vec3::ZERO;
            for b in 0..BONES {
                if w[b] > 0.0 {
                    y += w[b] * world[b].apply(x);
                }
            }
            y
        })
        .collect();
    TriMesh { positions, faces: rest.faces.clone() }
}

/// For every vertex of `b_rest`, the index of the nearest vertex of `a_rest` (Euclidean, rest shapes),
/// #V_b. Uses a uniform grid (about one vertex of `a` per cell), so 10k x 10k takes milliseconds.
/// Returns an empty vector if `a_rest` has no finite vertex; non-finite vertices of `b` map to 0.
pub fn ground_truth_by_rest_position(a_rest: &TriMesh, b_rest: &TriMesh) -> Vec<usize> {
    let pts: Vec<(usize, Vec3)> =
        a_rest.positions.iter().copied().enumerate().filter(|(_, p)| p.is_finite()).collect();
    if pts.is_empty() {
        return Vec::new();
    }
    let mut lo = pts[0].1;
    let mut hi = pts[0].1;
    for &(_, p) in &pts {
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let ext = (hi - lo).max(Vec3::splat(1e-9));
    let cell = (ext.x * ext.y * ext.z / pts.len() as Real).cbrt().max(ext.max_element() / 256.0).max(1e-9);
    let dims = [0, 1, 2].map(|a| ((ext[a] / cell).floor() as usize + 1).min(1024));
    let cell_of = |p: Vec3| -> [usize; 3] {
        [0, 1, 2].map(|a| (((p[a] - lo[a]) / cell).floor().max(0.0) as usize).min(dims[a] - 1))
    };
    let lin = |c: [usize; 3]| c[0] + dims[0] * (c[1] + dims[1] * c[2]);
    let ncell = dims[0] * dims[1] * dims[2];
    let mut start = vec![0usize; ncell + 1];
    for &(_, p) in &pts {
        start[lin(cell_of(p)) + 1] += 1;
    }
    for i in 0..ncell {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut items = vec![0usize; pts.len()];
    for (k, &(_, p)) in pts.iter().enumerate() {
        let c = lin(cell_of(p));
        items[fill[c]] = k;
        fill[c] += 1;
    }
    let max_ring = dims.iter().copied().max().unwrap_or(1);
    b_rest
        .positions
        .iter()
        .map(|&q| {
            if !q.is_finite() {
                return 0;
            }
            let c = cell_of(q);
            let mut best = (Real::INFINITY, 0usize);
            for r in 0..=max_ring {
                let rng = |a: usize| (c[a].saturating_sub(r), (c[a] + r).min(dims[a] - 1));
                let (x0, x1) = rng(0);
                let (y0, y1) = rng(1);
                let (z0, z1) = rng(2);
                for z in z0..=z1 {
                    for y in y0..=y1 {
                        for x in x0..=x1 {
                            let cheb = x.abs_diff(c[0]).max(y.abs_diff(c[1])).max(z.abs_diff(c[2]));
                            if cheb != r {
                                continue;
                            }
                            let id = lin([x, y, z]);
                            for &k in &items[start[id]..start[id + 1]] {
                                let d = pts[k].1.distance_squared(q);
                                if d < best.0 || (d == best.0 && pts[k].0 < best.1) {
                                    best = (d, pts[k].0);
                                }
                            }
                        }
                    }
                }
                let reach = r as Real * cell;
                if best.0.is_finite() && best.0 <= reach * reach {
                    break;
                }
            }
            best.1
        })
        .collect()
}
