//! Coarse-to-fine Horn-Schunck over an image pyramid with warping, dispatching the kernels of [`super::cpu`]
//! over all pixels (the CPU counterpart of the GPU command sequence).

use super::cpu;
use super::params::{KernelParams, ResampleParams};
use crate::parallel::for_each_chunk;

/// Settings of one flow solve on a stack of images (all faces at once). Part of
/// [`super::RegistrationOptions`]; documented there.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveSettings {
    /// `alpha^2` handed to the kernel (`4 alpha^2` of the energy; see [`super::cpu`]).
    pub alpha2: f32,
    /// Jacobi relaxation factor (1 = plain Jacobi).
    pub omega: f32,
    /// Jacobi iterations per warp.
    pub iterations: usize,
    /// Warps (re-linearisations) per pyramid level.
    pub warps: usize,
    /// Number of pyramid levels (1 = the given resolution only).
    pub pyramid_levels: usize,
    /// Share of the flow carried by image 0 when warping (0.5 symmetric, 0 one-sided).
    pub warp_split: f32,
}

/// A stack of `faces x channels` images of `width x height` pixels, `[face][channel][y][x]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageStack {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Number of faces.
    pub faces: u32,
    /// Number of channels.
    pub channels: u32,
    /// The values, `faces * channels * height * width`.
    pub data: Vec<f32>,
}

impl ImageStack {
    /// The 2 x 2 box-downsampled stack (sizes `ceil(n / 2)`).
    pub fn downsample(&self) -> ImageStack {
        let dw = self.width.div_ceil(2).max(1);
        let dh = self.height.div_ceil(2).max(1);
        let planes = self.faces * self.channels;
        let p = ResampleParams { src_width: self.width, src_height: self.height, dst_width: dw, dst_height: dh, planes, _pad: [0; 3] };
        let mut data = vec![0.0f32; (planes * dw * dh) as usize];
        let (src_len, dst_len) = ((self.width * self.height) as usize, (dw * dh) as usize);
        // one plane per job, each with its own slices (plane 0 of them)
        for_each_chunk(&mut data, dst_len, |plane, out| {
            let src = chunk(&self.data, plane, src_len);
            for y in 0..dh {
                for x in 0..dw {
                    cpu::downsample_step(&p, src, out, x, y, 0);
                }
            }
        });
        ImageStack { width: dw, height: dh, faces: self.faces, channels: self.channels, data }
    }
}

fn upsample_flow(flow: &[f32], sw: u32, sh: u32, dw: u32, dh: u32, faces: u32) -> Vec<f32> {
    let p = ResampleParams { src_width: sw, src_height: sh, dst_width: dw, dst_height: dh, planes: 2 * faces, _pad: [0; 3] };
    let mut out = vec![0.0f32; (2 * faces * dw * dh) as usize];
    let (src_len, dst_len) = (2 * (sw * sh) as usize, 2 * (dw * dh) as usize);
    // one face (its two planes, 0 and 1 of its own slices: the kernel scales by the plane's parity) per job
    for_each_chunk(&mut out, dst_len, |face, dst| {
        let src = chunk(flow, face, src_len);
        for plane in 0..2 {
            for y in 0..dh {
                for x in 0..dw {
                    cpu::upsample_flow_step(&p, src, dst, x, y, plane);
                }
            }
        }
    });
    out
}

/// Chunk `i` of `len` values of `buf`. The kernel dispatches below run per face (or plane) with
/// [`for_each_chunk`]: a job hands a kernel its face's (plane's) slices of every buffer with face (plane)
/// index 0, which addresses the same elements as the whole buffers with the chunk's index.
fn chunk(buf: &[f32], i: usize, len: usize) -> &[f32] {
    &buf[i * len..(i + 1) * len]
}

/// One Jacobi iteration of every pixel of every face ([`cpu::horn_schunck_pixel`], a row at a time through
/// [`cpu::horn_schunck_row`], the same values), faces in parallel natively. Buffers as
/// [`cpu::horn_schunck_step`]'s.
fn jacobi_sweep(params: &KernelParams, motion: &[f32], flow_in: &[f32], flow_out: &mut [f32]) {
    let npix = (params.width * params.height) as usize;
    let w = params.width as usize;
    let per_face = |face: usize, chunk: &mut [f32]| {
        let (u, v) = chunk.split_at_mut(npix);
        for y in 0..params.height {
            let row = y as usize * w..(y as usize + 1) * w;
            cpu::horn_schunck_row(params, motion, flow_in, y, face as u32, &mut u[row.clone()], &mut v[row]);
        }
    };
    for_each_chunk(flow_out, 2 * npix, per_face);
}

/// Horn-Schunck flow from `img0` to `img1` (same shape): coarse to fine over `settings.pyramid_levels`
/// levels (stopping at 4 pixels), `settings.warps` warps per level, `settings.iterations` Jacobi iterations
/// per warp. `weights`: one non-negative weight per channel.
///
/// Returns the flow at the finest level, `[face][component][y][x]` in pixels, defined on the midway grid
/// when `warp_split = 0.5` (image 0 at `x - w/2` matches image 1 at `x + w/2`), on image 0's grid when 0.
pub fn solve_flow(img0: &ImageStack, img1: &ImageStack, weights: &[f32], settings: &SolveSettings) -> Vec<f32> {
    let mut levels0 = vec![img0.clone()];
    let mut levels1 = vec![img1.clone()];
    while levels0.len() < settings.pyramid_levels.max(1) {
        let last = levels0.last().expect("non-empty");
        if last.width < 8 || last.height < 8 {
            break;
        }
        let d0 = last.downsample();
        let d1 = levels1.last().expect("non-empty").downsample();
        levels0.push(d0);
        levels1.push(d1);
    }
    let faces = img0.faces;
    let channels = img0.channels;
    let mut flow: Vec<f32> = Vec::new();
    let mut prev_dims = (0u32, 0u32);
    for l in (0..levels0.len()).rev() {
        let (a, b) = (&levels0[l], &levels1[l]);
        let (w, h) = (a.width, a.height);
        flow = if flow.is_empty() { vec![0.0; (2 * faces * w * h) as usize] } else { upsample_flow(&flow, prev_dims.0, prev_dims.1, w, h, faces) };
        prev_dims = (w, h);
        let params = KernelParams {
            width: w,
            height: h,
            faces,
            channels,
            alpha2: settings.alpha2,
            omega: settings.omega,
            warp_split: settings.warp_split,
            _pad: 0,
        };
        let n_img = (faces * channels * w * h) as usize;
        let mut w0 = vec![0.0f32; n_img];
        let mut w1 = vec![0.0f32; n_img];
        let mut motion = vec![0.0f32; (5 * faces * w * h) as usize];
        let mut scratch = vec![0.0f32; flow.len()];
        // per-face lengths of the images (channels planes), the flow (2) and the motion tensor (5)
        let npix = (w * h) as usize;
        let (image_len, flow_len) = (channels as usize * npix, 2 * npix);
        for _ in 0..settings.warps.max(1) {
            for (image, warped, scale) in [(&a.data, &mut w0, -settings.warp_split), (&b.data, &mut w1, 1.0 - settings.warp_split)] {
                for_each_chunk(warped, image_len, |face, out| {
                    let (image, flow) = (chunk(image, face, image_len), chunk(&flow, face, flow_len));
                    for y in 0..h {
                        for x in 0..w {
                            cpu::warp_step(&params, image, flow, scale, out, x, y, 0);
                        }
                    }
                });
            }
            for_each_chunk(&mut motion, 5 * npix, |face, out| {
                let (i0, i1, flow) = (chunk(&w0, face, image_len), chunk(&w1, face, image_len), chunk(&flow, face, flow_len));
                for y in 0..h {
                    for x in 0..w {
                        cpu::gradient_step(&params, i0, i1, weights, flow, out, x, y, 0);
                    }
                }
            });
            for _ in 0..settings.iterations {
                jacobi_sweep(&params, &motion, &flow, &mut scratch);
                std::mem::swap(&mut flow, &mut scratch);
            }
        }
    }
    flow
}

/// The inputs of one flow solve of a registration: the source and target stacks sampled on the level's grid
/// (same shape), one weight per channel, and the solve settings. Made by
/// [`super::Registrar::next_problem`]; solved by [`FlowProblem::solve_cpu`] (this module's
/// [`solve_flow`]) or by the GPU twin `optical_flow::gpu::solve_flow_gpu` (feature `gpu`); the flow goes
/// back through [`super::Registrar::apply_flow`].
#[derive(Debug, Clone, PartialEq)]
pub struct FlowProblem {
    /// Image 0: the source mesh sampled on the grid (faces x channels x height x width).
    pub img0: ImageStack,
    /// Image 1: the target mesh sampled on the same grid.
    pub img1: ImageStack,
    /// One non-negative weight per channel (`img0.channels` values).
    pub weights: Vec<f32>,
    /// The solve settings of the level.
    pub settings: SolveSettings,
}

impl FlowProblem {
    /// The flow on the CPU: [`solve_flow`] (faces x 2 x height x width, pixels).
    pub fn solve_cpu(&self) -> Vec<f32> {
        solve_flow(&self.img0, &self.img1, &self.weights, &self.settings)
    }

    /// Number of `f32` values of the flow this problem's solve returns (`faces * 2 * height * width`).
    pub fn flow_len(&self) -> usize {
        2 * self.img0.faces as usize * self.img0.width as usize * self.img0.height as usize
    }
}
