//! Sampling per-vertex signals of a spherical mesh at arbitrary directions (point location by ray casting
//! from the centre + barycentric interpolation), and sampling a sampler onto a grid.

use super::cube_map::{owner_face, CubeMap, FACE_FRAMES};
use super::pyramid::ImageStack;
use crate::math::{triple, Real, Vec3};
use std::sync::OnceLock;

/// Spatial index of the triangles of a mesh around the origin by direction: each triangle is binned in
/// the cells of a gnomonic cube grid (`6 x B x B`, `B ~ sqrt(#F / 6)`) that its central projection
/// overlaps; triangles wider than 0.25 rad (angular radius about their centroid) go into a list checked on
/// every query. A query never misses: the triangle whose cone contains the direction is always among the
/// candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionLocator {
    bins: usize,
    offsets: Vec<u32>,
    items: Vec<u32>,
    big: Vec<u32>,
}

fn gnomonic(face: usize, d: Vec3) -> Option<(Real, Real)> {
    let [n, eu, ev] = FACE_FRAMES[face];
    let dn = d.dot(n);
    if dn <= 0.05 * d.length() {
        return None;
    }
    Some((d.dot(eu) / dn, d.dot(ev) / dn))
}

impl DirectionLocator {
    /// Builds the index on the calling thread. `positions`: #V (any radius, around the origin); `faces`:
    /// #F, valid indices.
    pub fn new(positions: &[Vec3], faces: &[[usize; 3]]) -> Self {
        Self::build(positions, faces, false, None)
    }

    /// [`DirectionLocator::new`], the six cube faces' bins filled natively (feature `parallel`) on the thread
    /// pool, each by its own pass over the triangles in file order: every bin lists its triangles in file
    /// order either way, so the index, and every [`DirectionLocator::locate`], is the same. Not for a build
    /// that threads may wait for (a lazily built one, [`MeshSampler::locator`]): a thread waiting for its
    /// jobs may pick up another that waits for the same build.
    pub fn new_parallel(positions: &[Vec3], faces: &[[usize; 3]]) -> Self {
        Self::build(positions, faces, true, None)
    }

    /// An index that answers [`DirectionLocator::locate`] as [`DirectionLocator::new`]'s does for each of
    /// `directions` (and any direction in the same bins), with only those bins filled: one pass over the
    /// triangles for each cube face that owns one of the directions. Other directions are answered from
    /// empty bins (the wide triangles, then every triangle), so not necessarily as by the whole index. For
    /// a few queries, where building the whole index would cost more than they do (the pixels
    /// [`MeshSampler::rasterize_cube`] leaves to point location). Zero and non-finite directions are
    /// skipped ([`DirectionLocator::locate`] answers them `None` anyway).
    pub fn for_directions(positions: &[Vec3], faces: &[[usize; 3]], directions: &[Vec3]) -> Self {
        let bins = Self::bins_for(faces.len());
        let mut wanted = vec![false; 6 * bins * bins];
        for &d in directions.iter().filter(|d| **d != Vec3::ZERO && d.is_finite()) {
            wanted[Self::cell_of(bins, d)] = true;
        }
        Self::build(positions, faces, false, Some(&wanted))
    }

    /// Bins per side of each cube face for `face_count` triangles.
    fn bins_for(face_count: usize) -> usize {
        (((face_count as f64) / 6.0).sqrt().ceil() as usize).clamp(1, 256)
    }

    /// The bin of direction `d` (non-zero, finite): its owner cube face and gnomonic coordinates there.
    fn cell_of(bins: usize, d: Vec3) -> usize {
        let face = owner_face(d);
        let (a, b) = gnomonic(face, d).unwrap_or((0.0, 0.0));
        let to_bin = |a: Real| (((a + 1.0) * 0.5 * bins as Real).floor() as i64).clamp(0, bins as i64 - 1) as usize;
        (face * bins + to_bin(b)) * bins + to_bin(a)
    }

    /// The index over all bins (`wanted` none) or over the bins `wanted` marks (`6 x bins x bins` flags,
    /// the others left empty); every filled bin lists the same triangles, in file order, either way.
    fn build(positions: &[Vec3], faces: &[[usize; 3]], parallel: bool, wanted: Option<&[bool]>) -> Self {
        let bins = Self::bins_for(faces.len());
        let unit: Vec<Vec3> = positions.iter().map(|p| p.normalize_or_zero()).collect();
        let corners = |f: &[usize; 3]| [unit[f[0]], unit[f[1]], unit[f[2]]];
        // a triangle wider than 0.25 rad about its centroid (or around the origin) goes into `big`
        let is_big = |p: &[Vec3; 3]| {
            let c = (p[0] + p[1] + p[2]).normalize_or_zero();
            let cos_r = p.iter().map(|q| q.dot(c)).fold(1.0, Real::min);
            c == Vec3::ZERO || cos_r < 0.25f64.cos()
        };
        let big: Vec<u32> = (0..faces.len() as u32).filter(|&fi| is_big(&corners(&faces[fi as usize]))).collect();
        let to_bin = |a: Real| (((a + 1.0) * 0.5 * bins as Real).floor() as i64).clamp(0, bins as i64 - 1) as usize;
        // the bins of one cube face: `bins x bins` lists of triangle indices, each in file order
        let face_bins = |face: usize| -> Vec<Vec<u32>> {
            let mut cell_lists: Vec<Vec<u32>> = vec![Vec::new(); bins * bins];
            let wanted = wanted.map(|w| &w[face * bins * bins..(face + 1) * bins * bins]);
            if wanted.is_some_and(|w| !w.contains(&true)) {
                return cell_lists;
            }
            // every vertex's gnomonic coordinates on this cube face, once per vertex rather than once per
            // corner of every triangle (the same values)
            let projected: Vec<Option<(Real, Real)>> = unit.iter().map(|&q| gnomonic(face, q)).collect();
            let mut next_big = big.iter().peekable();
            for (fi, f) in faces.iter().enumerate() {
                if next_big.next_if(|&&b| b as usize == fi).is_some() {
                    continue;
                }
                let mut lo = [Real::INFINITY; 2];
                let mut hi = [Real::NEG_INFINITY; 2];
                let mut ok = true;
                for &v in f {
                    match projected[v] {
                        Some((a, b)) => {
                            lo[0] = lo[0].min(a);
                            lo[1] = lo[1].min(b);
                            hi[0] = hi[0].max(a);
                            hi[1] = hi[1].max(b);
                        }
                        None => ok = false,
                    }
                }
                if !ok || lo[0] > 1.0 || lo[1] > 1.0 || hi[0] < -1.0 || hi[1] < -1.0 {
                    continue;
                }
                let eps = 1e-9;
                for j in to_bin(lo[1] - eps)..=to_bin(hi[1] + eps) {
                    for i in to_bin(lo[0] - eps)..=to_bin(hi[0] + eps) {
                        if wanted.is_none_or(|w| w[j * bins + i]) {
                            cell_lists[j * bins + i].push(fi as u32);
                        }
                    }
                }
            }
            cell_lists
        };
        let mut per_face: Vec<Vec<Vec<u32>>> = vec![Vec::new(); 6];
        let fill = |face: usize, slot: &mut [Vec<Vec<u32>>]| slot[0] = face_bins(face);
        if parallel {
            crate::parallel::for_each_chunk(&mut per_face, 1, fill);
        } else {
            per_face.chunks_mut(1).enumerate().for_each(|(face, slot)| fill(face, slot));
        }
        let mut offsets = Vec::with_capacity(6 * bins * bins + 1);
        let mut items = Vec::new();
        offsets.push(0);
        for l in per_face.iter().flatten() {
            items.extend_from_slice(l);
            offsets.push(items.len() as u32);
        }
        Self { bins, offsets, items, big }
    }

    /// The triangle hit by the ray from the origin along `d` and its barycentric coordinates (clamped to
    /// the triangle and renormalised; when the ray passes between triangles numerically, the most nearly
    /// containing candidate). `None` only for an empty mesh or `d = 0`.
    pub fn locate(&self, positions: &[Vec3], faces: &[[usize; 3]], d: Vec3) -> Option<(usize, [Real; 3])> {
        if d == Vec3::ZERO || !d.is_finite() {
            return None;
        }
        let cell = Self::cell_of(self.bins, d);
        let cands = &self.items[self.offsets[cell] as usize..self.offsets[cell + 1] as usize];
        let mut best: Option<(usize, [Real; 3], Real)> = None;
        let test = |t: u32, best: &mut Option<(usize, [Real; 3], Real)>| {
            let f = faces[t as usize];
            let (p0, p1, p2) = (positions[f[0]], positions[f[1]], positions[f[2]]);
            let l = [triple(d, p1, p2), triple(d, p2, p0), triple(d, p0, p1)];
            let s = l[0] + l[1] + l[2];
            if s == 0.0 || !s.is_finite() {
                return;
            }
            // the ray must hit the triangle's plane in front of the origin
            let nrm = (p1 - p0).cross(p2 - p0);
            if p0.dot(nrm) * d.dot(nrm) <= 0.0 {
                return;
            }
            let bary = [l[0] / s, l[1] / s, l[2] / s];
            let score = bary[0].min(bary[1]).min(bary[2]);
            if best.as_ref().is_none_or(|b| score > b.2) {
                *best = Some((t as usize, bary, score));
            }
        };
        cands.iter().for_each(|&t| test(t, &mut best));
        self.big.iter().for_each(|&t| test(t, &mut best));
        if best.as_ref().is_none_or(|b| b.2 < -1e-6) {
            // should not happen for a closed mesh around the origin: fall back to all triangles
            (0..faces.len() as u32).for_each(|t| test(t, &mut best));
        }
        let (t, mut bary, _) = best?;
        for v in bary.iter_mut() {
            *v = v.max(0.0);
        }
        let s = bary[0] + bary[1] + bary[2];
        if s > 0.0 {
            bary.iter_mut().for_each(|v| *v /= s);
        } else {
            bary = [1.0 / 3.0; 3];
        }
        Some((t, bary))
    }
}

/// Per-vertex signals of a spherical mesh, sampled at directions by ray casting + barycentric interpolation.
#[derive(Debug, Clone)]
pub struct MeshSampler<'a> {
    positions: &'a [Vec3],
    faces: &'a [[usize; 3]],
    /// `[vertex][channel]`, f32, weighted channels.
    values: Vec<f32>,
    channels: usize,
    /// Built on first use ([`MeshSampler::sample`]); [`MeshSampler::rasterize_cube`] does not need it. Built
    /// for every rasterised mesh, it took about 5% of the processor time of a whole match (Sumner cat-01 ->
    /// cat-05, `perf`), for the rare pixels no triangle claims.
    locator: OnceLock<DirectionLocator>,
}

impl<'a> MeshSampler<'a> {
    /// `positions`: #V on (or near) the unit sphere; `faces`: #F with valid indices (unchecked here; the
    /// driver validates); `channels[k]`: #V values of channel k, each multiplied by `scale[k]` and offset by
    /// `-offset[k] * scale[k]` (normalisation).
    pub fn new(positions: &'a [Vec3], faces: &'a [[usize; 3]], channels: &[Vec<f64>], offset: &[f64], scale: &[f64]) -> Self {
        let nk = channels.len();
        let mut values = vec![0.0f32; positions.len() * nk];
        for (k, ch) in channels.iter().enumerate() {
            for (v, &x) in ch.iter().enumerate() {
                values[v * nk + k] = ((x - offset[k]) * scale[k]) as f32;
            }
        }
        Self { positions, faces, values, channels: nk, locator: OnceLock::new() }
    }

    /// The point-location index, built on the first call (sequentially: the build starts no parallel work,
    /// so threads that wait for it cannot be asked to run it again).
    pub fn locator(&self) -> &DirectionLocator {
        self.locator.get_or_init(|| DirectionLocator::new(self.positions, self.faces))
    }

    /// Builds the point-location index now (if not built yet) with [`DirectionLocator::new_parallel`]: for a
    /// caller about to query it from many threads, before any of them can wait for it.
    pub fn build_locator_in_parallel(&self) {
        self.locator.get_or_init(|| DirectionLocator::new_parallel(self.positions, self.faces));
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Writes the interpolated channels at direction `d` into `out` (length = channels; zeros when the mesh
    /// is empty).
    pub fn sample(&self, d: Vec3, out: &mut [f32]) {
        self.sample_with(self.locator(), d, out);
    }

    /// [`MeshSampler::sample`] through the index `locator` (of this sampler's mesh).
    fn sample_with(&self, locator: &DirectionLocator, d: Vec3, out: &mut [f32]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        if let Some((t, bary)) = locator.locate(self.positions, self.faces, d) {
            let f = self.faces[t];
            for (c, &vi) in f.iter().enumerate() {
                let w = bary[c] as f32;
                for (k, o) in out.iter_mut().enumerate().take(self.channels) {
                    *o += w * self.values[vi * self.channels + k];
                }
            }
        }
    }
}

/// A vertex seen from one cube face: its height over the face's plane (the dot product with the face's
/// normal, unit sphere), its gnomonic coordinates `(a, b)` on that plane, and its continuous pixel
/// coordinates `(x, y)` (NaN at or behind the face's horizon, height <= 0.05).
type FaceProjection = (Real, (Real, Real), (Real, Real));

impl MeshSampler<'_> {
    /// Samples the channels at every pixel centre of the 6 extended faces of `cube` (an image stack
    /// `[face][channel][y][x]`), with the same values as [`MeshSampler::sample`] at each pixel direction but
    /// computed by rasterisation: each triangle is centrally projected onto the plane of every face whose
    /// hemisphere holds it (great-circle edges stay straight there), the pixels inside its projection get
    /// the ray-cast barycentric interpolation (gnomonic barycentrics `mu_i` reweighted by `1 / (p_i . n)`),
    /// and the rare pixels no triangle claims (triangles reaching past 87 degrees from a face normal) fall
    /// back to point location, through an index of only the bins those pixels fall in
    /// ([`DirectionLocator::for_directions`]). Where triangles share a pixel, the one that contains it most
    /// deeply wins (as in [`DirectionLocator::locate`]). Faces run in parallel natively.
    pub fn rasterize_cube(&self, cube: &CubeMap) -> ImageStack {
        let n = cube.size;
        let nk = self.channels;
        let npix = n * n;
        // (face, its pixels no triangle claims), for point location after the faces are rasterised
        let unclaimed: std::sync::Mutex<Vec<(usize, Vec<usize>)>> = std::sync::Mutex::new(Vec::new());
        let per_face = |face: usize, out: &mut [f32]| {
            let [nrm, eu, ev] = FACE_FRAMES[face];
            // separable pixel coordinates: column x has gnomonic a_x, row y has b_y
            let a_of: Vec<Real> = (0..n).map(|i| cube.a_of_s(cube.coords_of_pixel(i as Real, 0.0).0)).collect();
            let mut best = vec![Real::NEG_INFINITY; npix];
            let px = |a: Real| cube.pixel_of_coords(cube.s_of_a(a), 0.0).0;
            // each vertex's height over the face's plane, gnomonic coordinates and their continuous pixel
            // coordinates (`px`, an arctangent each on the equi-angular projection), once per vertex rather
            // than once per corner of every triangle (the same values; those of vertices at or behind the
            // face's horizon are never read, their pixel coordinates not computed)
            let projected: Vec<FaceProjection> = self
                .positions
                .iter()
                .map(|p| {
                    let dn = p.dot(nrm);
                    let (a, b) = (p.dot(eu) / dn, p.dot(ev) / dn);
                    let pixel = if dn > 0.05 { (px(a), px(b)) } else { (Real::NAN, Real::NAN) };
                    (dn, (a, b), pixel)
                })
                .collect();
            for f in self.faces {
                let dn = [projected[f[0]].0, projected[f[1]].0, projected[f[2]].0];
                if dn.iter().any(|&d| d <= 0.05) {
                    continue;
                }
                let q: [(Real, Real); 3] = std::array::from_fn(|i| projected[f[i]].1);
                // `px` of the least (or greatest) of the corners' gnomonic coordinates along `axis` (0: a, 1:
                // b): the stored `px` of the corner that has it, the same value as `px` of the extreme
                let px_of_extreme = |axis: usize, greatest: bool| {
                    let coord = |i: usize| if axis == 0 { q[i].0 } else { q[i].1 };
                    let mut at = 0;
                    for i in 1..3 {
                        if (greatest && coord(i) > coord(at)) || (!greatest && coord(i) < coord(at)) {
                            at = i;
                        }
                    }
                    let pixel = projected[f[at]].2;
                    if axis == 0 { pixel.0 } else { pixel.1 }
                };
                let x0 = (px_of_extreme(0, false) - 1e-9).ceil().max(0.0);
                let x1 = (px_of_extreme(0, true) + 1e-9).floor().min((n - 1) as Real);
                let y0 = (px_of_extreme(1, false) - 1e-9).ceil().max(0.0);
                let y1 = (px_of_extreme(1, true) + 1e-9).floor().min((n - 1) as Real);
                if x0 > x1 || y0 > y1 {
                    continue;
                }
                let area = (q[1].0 - q[0].0) * (q[2].1 - q[0].1) - (q[2].0 - q[0].0) * (q[1].1 - q[0].1);
                if area.abs() < 1e-300 || !area.is_finite() {
                    continue;
                }
                let inv = 1.0 / area;
                for y in y0 as usize..=y1 as usize {
                    let b = a_of[y];
                    for x in x0 as usize..=x1 as usize {
                        let a = a_of[x];
                        let e = |i: usize, j: usize| ((q[i].0 - a) * (q[j].1 - b) - (q[j].0 - a) * (q[i].1 - b)) * inv;
                        let mu = [e(1, 2), e(2, 0), e(0, 1)];
                        let score = mu[0].min(mu[1]).min(mu[2]);
                        let idx = y * n + x;
                        if score < -1e-9 || score <= best[idx] {
                            continue;
                        }
                        best[idx] = score;
                        let mut l = [mu[0].max(0.0) / dn[0], mu[1].max(0.0) / dn[1], mu[2].max(0.0) / dn[2]];
                        let s = l[0] + l[1] + l[2];
                        if s > 0.0 {
                            l.iter_mut().for_each(|v| *v /= s);
                        } else {
                            l = [1.0 / 3.0; 3];
                        }
                        for k in 0..nk {
                            let mut acc = 0.0f32;
                            for c in 0..3 {
                                acc += l[c] as f32 * self.values[f[c] * nk + k];
                            }
                            out[k * npix + idx] = acc;
                        }
                    }
                }
            }
            let left: Vec<usize> = (0..npix).filter(|&idx| best[idx] == Real::NEG_INFINITY).collect();
            if !left.is_empty() {
                unclaimed.lock().unwrap_or_else(|e| e.into_inner()).push((face, left));
            }
        };
        let mut data = vec![0.0f32; 6 * nk * npix];
        crate::parallel::for_each_chunk(&mut data, nk * npix, per_face);
        // the pixels no triangle claimed (usually a few dozen), by point location through an index of only
        // the bins they fall in: the same answers as the whole index, whose build passes over all triangles
        // for every cube face. Faces in order, so the work is the same on every run
        let mut unclaimed = unclaimed.into_inner().unwrap_or_else(|e| e.into_inner());
        if !unclaimed.is_empty() {
            unclaimed.sort_unstable_by_key(|(face, _)| *face);
            let pixel_direction = |face: usize, idx: usize| cube.pixel_direction(face, (idx % n) as Real, (idx / n) as Real);
            let directions: Vec<Vec3> = unclaimed.iter().flat_map(|(face, left)| left.iter().map(|&idx| pixel_direction(*face, idx))).collect();
            let locator = DirectionLocator::for_directions(self.positions, self.faces, &directions);
            let mut buf = vec![0.0f32; nk];
            let mut d = directions.iter();
            for (face, left) in &unclaimed {
                let out = &mut data[face * nk * npix..(face + 1) * nk * npix];
                for &idx in left {
                    self.sample_with(&locator, *d.next().expect("one direction per pixel"), &mut buf);
                    for k in 0..nk {
                        out[k * npix + idx] = buf[k];
                    }
                }
            }
        }
        ImageStack { width: n as u32, height: n as u32, faces: 6, channels: nk as u32, data }
    }
}
