//! CPU reference kernels of the Horn-Schunck optical flow, written like compute shaders.
//!
//! Every kernel is a function of one pixel `(x, y, face)` (or `(x, y, plane)`) that reads whole input
//! buffers and writes only its own output element(s), so a dispatch over all pixels is order independent
//! and parallel, exactly as in the WGSL twins (`gpu/*.wgsl`, same names). All image arithmetic is `f32`,
//! as on the GPU. Buffer layouts are documented on [`KernelParams`] and [`ResampleParams`].
//!
//! The flow problem (multi-channel Horn-Schunck, linearised around the current flow `w0`):
//! minimise `sum_k c_k (g_k . (w - w0) + It_k)^2 + alpha^2 |grad w|^2` per face, with `g_k` the mean of the
//! gradients of the two warped images and `It_k` their difference. The Euler-Lagrange equations discretised
//! with the 4-neighbour Laplacian `lap w = 4 (wbar - w)` give the Jacobi update of [`horn_schunck_step`]:
//! `(J + alpha2 I) w = alpha2 wbar - b'`, `J = sum c_k g_k g_k^T`, `b' = sum c_k g_k (It_k - g_k . w0)`,
//! where `alpha2 = 4 alpha^2` is what the kernel receives (the classic Horn-Schunck convention).
//! Borders are Neumann (indices clamped).

use super::params::{KernelParams, ResampleParams};

/// Workgroup size of the 2-D kernels in the WGSL twins (8 x 8); the CPU dispatch ignores it.
pub const WORKGROUP_SIZE: u32 = 8;

#[inline]
fn clampi(i: i64, n: u32) -> usize {
    i.clamp(0, n as i64 - 1) as usize
}

/// Bilinear sample of plane `plane` (a `width x height` image inside `buf`) at continuous pixel coordinates
/// `(fx, fy)` (pixel centres at integers), clamped to the border.
#[inline]
pub fn bilinear(buf: &[f32], width: u32, height: u32, plane: usize, fx: f32, fy: f32) -> f32 {
    let fx = fx.clamp(0.0, (width - 1) as f32);
    let fy = fy.clamp(0.0, (height - 1) as f32);
    let x0 = fx.floor();
    let y0 = fy.floor();
    let tx = fx - x0;
    let ty = fy - y0;
    let (x0, y0) = (x0 as i64, y0 as i64);
    let base = plane * (width * height) as usize;
    let w = width as usize;
    let xa = clampi(x0, width);
    let xb = clampi(x0 + 1, width);
    let ya = clampi(y0, height);
    let yb = clampi(y0 + 1, height);
    let v00 = buf[base + ya * w + xa];
    let v10 = buf[base + ya * w + xb];
    let v01 = buf[base + yb * w + xa];
    let v11 = buf[base + yb * w + xb];
    let top = v00 + (v10 - v00) * tx;
    let bot = v01 + (v11 - v01) * tx;
    top + (bot - top) * ty
}

/// Warps one pixel of all channels: `out[face][k][y][x] = image(face, k, x + s u, y + s v)` (bilinear,
/// clamped), with `(u, v) = flow(face, x, y)` and `s = scale`.
///
/// `image`, `out`: faces x channels x height x width; `flow`: faces x 2 x height x width. The driver calls it
/// with `scale = -params.warp_split` for image 0 and `1 - params.warp_split` for image 1.
#[allow(clippy::too_many_arguments)]
pub fn warp_step(params: &KernelParams, image: &[f32], flow: &[f32], scale: f32, out: &mut [f32], x: u32, y: u32, face: u32) {
    let (w, h) = (params.width, params.height);
    let npix = (w * h) as usize;
    let idx = (y * w + x) as usize;
    let fbase = face as usize * 2 * npix;
    let u = flow[fbase + idx];
    let v = flow[fbase + npix + idx];
    let fx = x as f32 + scale * u;
    let fy = y as f32 + scale * v;
    for k in 0..params.channels as usize {
        let plane = face as usize * params.channels as usize + k;
        out[plane * npix + idx] = bilinear(image, w, h, plane, fx, fy);
    }
}

/// Computes the motion tensor of one pixel from the two warped images (see the module docs).
///
/// `img0`, `img1`: warped images, faces x channels x height x width; `weights`: one weight per channel
/// (`c_k >= 0`); `flow0`: the flow the images were warped with (faces x 2 x height x width), used to
/// re-centre the linearisation; `motion`: faces x 5 x height x width output (entries on [`KernelParams`]).
/// Gradients are central differences (one-sided at borders) of each image, averaged over the two images;
/// `It = img1 - img0`.
#[allow(clippy::too_many_arguments)]
pub fn gradient_step(
    params: &KernelParams,
    img0: &[f32],
    img1: &[f32],
    weights: &[f32],
    flow0: &[f32],
    motion: &mut [f32],
    x: u32,
    y: u32,
    face: u32,
) {
    let (w, h) = (params.width, params.height);
    let npix = (w * h) as usize;
    let wu = w as usize;
    let idx = y as usize * wu + x as usize;
    let xm = clampi(x as i64 - 1, w);
    let xp = clampi(x as i64 + 1, w);
    let ym = clampi(y as i64 - 1, h);
    let yp = clampi(y as i64 + 1, h);
    let dx = (xp - xm).max(1) as f32;
    let dy = (yp - ym).max(1) as f32;
    let y_us = y as usize;
    let x_us = x as usize;
    let fbase = face as usize * 2 * npix;
    let u0 = flow0[fbase + idx];
    let v0 = flow0[fbase + npix + idx];
    let (mut j11, mut j12, mut j22, mut b1, mut b2) = (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for k in 0..params.channels as usize {
        let c = weights[k];
        if c == 0.0 {
            continue;
        }
        let base = (face as usize * params.channels as usize + k) * npix;
        let gx = 0.5
            * ((img0[base + y_us * wu + xp] - img0[base + y_us * wu + xm])
                + (img1[base + y_us * wu + xp] - img1[base + y_us * wu + xm]))
            / dx;
        let gy = 0.5
            * ((img0[base + yp * wu + x_us] - img0[base + ym * wu + x_us])
                + (img1[base + yp * wu + x_us] - img1[base + ym * wu + x_us]))
            / dy;
        let it = img1[base + idx] - img0[base + idx] - (gx * u0 + gy * v0);
        j11 += c * gx * gx;
        j12 += c * gx * gy;
        j22 += c * gy * gy;
        b1 += c * gx * it;
        b2 += c * gy * it;
    }
    let mbase = face as usize * 5 * npix;
    motion[mbase + idx] = j11;
    motion[mbase + npix + idx] = j12;
    motion[mbase + 2 * npix + idx] = j22;
    motion[mbase + 3 * npix + idx] = b1;
    motion[mbase + 4 * npix + idx] = b2;
}

/// The Jacobi update of one pixel, returned instead of written (used by [`horn_schunck_step`] and by the
/// parallel dispatch): `w = (1 - omega) w_in + omega (J + alpha2 I)^-1 (alpha2 wbar - b')`, `wbar` the
/// 4-neighbour mean of `flow_in` (Neumann borders).
#[inline]
pub fn horn_schunck_pixel(params: &KernelParams, motion: &[f32], flow_in: &[f32], x: u32, y: u32, face: u32) -> [f32; 2] {
    let (w, h) = (params.width, params.height);
    let npix = (w * h) as usize;
    let wu = w as usize;
    let idx = y as usize * wu + x as usize;
    let xm = clampi(x as i64 - 1, w);
    let xp = clampi(x as i64 + 1, w);
    let ym = clampi(y as i64 - 1, h);
    let yp = clampi(y as i64 + 1, h);
    let fbase = face as usize * 2 * npix;
    let mut out = [0.0f32; 2];
    let mut mean = [0.0f32; 2];
    let mut cur = [0.0f32; 2];
    for (c, m) in mean.iter_mut().enumerate() {
        let p = fbase + c * npix;
        let row = y as usize * wu;
        *m = 0.25
            * (flow_in[p + row + xm] + flow_in[p + row + xp] + flow_in[p + ym * wu + x as usize] + flow_in[p + yp * wu + x as usize]);
        cur[c] = flow_in[p + idx];
    }
    let mbase = face as usize * 5 * npix;
    let j11 = motion[mbase + idx];
    let j12 = motion[mbase + npix + idx];
    let j22 = motion[mbase + 2 * npix + idx];
    let b1 = motion[mbase + 3 * npix + idx];
    let b2 = motion[mbase + 4 * npix + idx];
    let a = params.alpha2;
    let r1 = a * mean[0] - b1;
    let r2 = a * mean[1] - b2;
    let m11 = j11 + a;
    let m22 = j22 + a;
    let det = m11 * m22 - j12 * j12;
    let (s1, s2) = if det > 0.0 { ((m22 * r1 - j12 * r2) / det, (m11 * r2 - j12 * r1) / det) } else { (mean[0], mean[1]) };
    out[0] = cur[0] + params.omega * (s1 - cur[0]);
    out[1] = cur[1] + params.omega * (s2 - cur[1]);
    out
}

/// [`horn_schunck_pixel`] for every pixel of row `y` of image `face`, the same values bit for bit: writes
/// the flow's two components to `out_u` and `out_v` (`width` each). The pixels away from the left and right
/// borders go through one loop over slices with the kernel's operations in the kernel's order, which the
/// compiler can run on vector registers (no index clamping, no bounds checks); the two border pixels (and
/// rows narrower than 3) through the kernel itself. For the CPU sweep ([`super::pyramid`]); the kernel
/// stays the reference the WGSL twin follows.
pub fn horn_schunck_row(params: &KernelParams, motion: &[f32], flow_in: &[f32], y: u32, face: u32, out_u: &mut [f32], out_v: &mut [f32]) {
    let w = params.width as usize;
    let (out_u, out_v) = (&mut out_u[..w], &mut out_v[..w]);
    let border = |x: usize, out_u: &mut [f32], out_v: &mut [f32]| {
        let r = horn_schunck_pixel(params, motion, flow_in, x as u32, y, face);
        (out_u[x], out_v[x]) = (r[0], r[1]);
    };
    if w < 3 {
        (0..w).for_each(|x| border(x, out_u, out_v));
        return;
    }
    let npix = w * params.height as usize;
    let yu = y as usize;
    let ym = clampi(y as i64 - 1, params.height);
    let yp = clampi(y as i64 + 1, params.height);
    // the interior pixels x = 1 .. w - 2, as slices of length n starting at x (neighbours shifted by one)
    let n = w - 2;
    let fbase = face as usize * 2 * npix;
    let plane = |c: usize, row: usize, shift: usize| &flow_in[fbase + c * npix + row * w + shift..][..n];
    let (ul, ur, uu, ud, uc) = (plane(0, yu, 0), plane(0, yu, 2), plane(0, ym, 1), plane(0, yp, 1), plane(0, yu, 1));
    let (vl, vr, vu, vd, vc) = (plane(1, yu, 0), plane(1, yu, 2), plane(1, ym, 1), plane(1, yp, 1), plane(1, yu, 1));
    let mbase = face as usize * 5 * npix;
    let tensor = |c: usize| &motion[mbase + c * npix + yu * w + 1..][..n];
    let (j11, j12, j22, b1, b2) = (tensor(0), tensor(1), tensor(2), tensor(3), tensor(4));
    let (ou, ov) = (&mut out_u[1..][..n], &mut out_v[1..][..n]);
    let (a, omega) = (params.alpha2, params.omega);
    for i in 0..n {
        let mean0 = 0.25 * (ul[i] + ur[i] + uu[i] + ud[i]);
        let mean1 = 0.25 * (vl[i] + vr[i] + vu[i] + vd[i]);
        let r1 = a * mean0 - b1[i];
        let r2 = a * mean1 - b2[i];
        let m11 = j11[i] + a;
        let m22 = j22[i] + a;
        let det = m11 * m22 - j12[i] * j12[i];
        // both candidates computed, then one picked (the kernel's branch as a select, so that the loop
        // stays on vector registers; the quotients of a non-positive determinant are not used)
        let (q1, q2) = ((m22 * r1 - j12[i] * r2) / det, (m11 * r2 - j12[i] * r1) / det);
        let solvable = det > 0.0;
        let (s1, s2) = (if solvable { q1 } else { mean0 }, if solvable { q2 } else { mean1 });
        ou[i] = uc[i] + omega * (s1 - uc[i]);
        ov[i] = vc[i] + omega * (s2 - vc[i]);
    }
    border(0, out_u, out_v);
    border(w - 1, out_u, out_v);
}

/// One Jacobi iteration of multi-channel Horn-Schunck at pixel `(x, y)` of image `face`: reads `flow_in`,
/// writes `flow_out[face][0..2][y][x]` (see [`horn_schunck_pixel`] and the module docs).
///
/// `motion`: faces x 5 x height x width (from [`gradient_step`]); `flow_in`, `flow_out`: faces x 2 x height x
/// width, in pixels. Keep in sync with horn_schunck_step.wgsl.
#[allow(clippy::too_many_arguments)]
pub fn horn_schunck_step(params: &KernelParams, motion: &[f32], flow_in: &[f32], flow_out: &mut [f32], x: u32, y: u32, face: u32) {
    let npix = (params.width * params.height) as usize;
    let idx = (y * params.width + x) as usize;
    let r = horn_schunck_pixel(params, motion, flow_in, x, y, face);
    let fbase = face as usize * 2 * npix;
    flow_out[fbase + idx] = r[0];
    flow_out[fbase + npix + idx] = r[1];
}

/// 2 x 2 box downsampling of one output pixel of plane `plane`: the mean of the input pixels
/// `(2x + i, 2y + j)`, `i, j in {0, 1}`, clamped to the input (odd sizes repeat the last row/column).
pub fn downsample_step(params: &ResampleParams, src: &[f32], dst: &mut [f32], x: u32, y: u32, plane: u32) {
    let (sw, sh) = (params.src_width, params.src_height);
    let sbase = plane as usize * (sw * sh) as usize;
    let mut acc = 0.0f32;
    for j in 0..2 {
        for i in 0..2 {
            let sx = clampi(2 * x as i64 + i, sw);
            let sy = clampi(2 * y as i64 + j, sh);
            acc += src[sbase + sy * sw as usize + sx];
        }
    }
    let dbase = plane as usize * (params.dst_width * params.dst_height) as usize;
    dst[dbase + (y * params.dst_width + x) as usize] = 0.25 * acc;
}

/// Bilinear upsampling of a flow to a finer level, one output pixel of plane `plane` (plane = 2 face +
/// component): samples the coarse flow at the fine pixel centre and rescales it to fine pixels
/// (component 0 by `dst_width / src_width`, component 1 by `dst_height / src_height`).
pub fn upsample_flow_step(params: &ResampleParams, src: &[f32], dst: &mut [f32], x: u32, y: u32, plane: u32) {
    let sx = params.src_width as f32 / params.dst_width as f32;
    let sy = params.src_height as f32 / params.dst_height as f32;
    let fx = (x as f32 + 0.5) * sx - 0.5;
    let fy = (y as f32 + 0.5) * sy - 0.5;
    let v = bilinear(src, params.src_width, params.src_height, plane as usize, fx, fy);
    let scale = if plane % 2 == 0 { 1.0 / sx } else { 1.0 / sy };
    let dbase = plane as usize * (params.dst_width * params.dst_height) as usize;
    dst[dbase + (y * params.dst_width + x) as usize] = v * scale;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_sweep_gives_the_kernels_bits() {
        // random flows and motion tensors, some with a non-positive determinant (the kernel's fallback to
        // the mean), on images 1 to 17 pixels wide and 1 to 5 high, 2 faces
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for (width, height) in [(1, 1), (2, 3), (3, 1), (4, 5), (17, 4)] {
            let params = KernelParams { width, height, faces: 2, channels: 1, alpha2: 0.7, omega: 1.3, warp_split: 0.5, _pad: 0 };
            let npix = (width * height) as usize;
            let flow: Vec<f32> = (0..2 * 2 * npix).map(|_| 3.0 * next()).collect();
            let mut motion: Vec<f32> = (0..2 * 5 * npix).map(|_| next()).collect();
            // j11 far below -alpha2 and j22 above it at every third pixel of each face: det < 0 there
            for face in 0..2 {
                for i in (0..npix).step_by(3) {
                    motion[face * 5 * npix + i] = -5.0;
                    motion[face * 5 * npix + 2 * npix + i] = 0.5;
                }
            }
            let mut fallbacks = 0;
            for face in 0..2u32 {
                for y in 0..height {
                    let (mut u, mut v) = (vec![f32::NAN; width as usize], vec![f32::NAN; width as usize]);
                    horn_schunck_row(&params, &motion, &flow, y, face, &mut u, &mut v);
                    for x in 0..width {
                        let expected = horn_schunck_pixel(&params, &motion, &flow, x, y, face);
                        let got = [u[x as usize], v[x as usize]];
                        assert_eq!(got.map(f32::to_bits), expected.map(f32::to_bits), "{width} x {height}, face {face}, pixel ({x}, {y})");
                        let m = face as usize * 5 * npix + (y * width + x) as usize;
                        let (m11, m22, j12) = (motion[m] + 0.7, motion[m + 2 * npix] + 0.7, motion[m + npix]);
                        fallbacks += usize::from(m11 * m22 - j12 * j12 <= 0.0);
                    }
                }
            }
            assert!(fallbacks > 0, "{width} x {height}: no pixel took the kernel's fallback");
        }
    }
}
