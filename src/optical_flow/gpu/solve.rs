//! The GPU command sequence of [`crate::optical_flow::solve_flow`], and one-dispatch runs of each kernel.

use super::context::{ErrorScopes, GpuContext, Pipelines};
use crate::error::{Error, Result};
use crate::optical_flow::cpu::WORKGROUP_SIZE;
use crate::optical_flow::params::{KernelParams, ResampleParams};
use crate::optical_flow::pyramid::{ImageStack, SolveSettings};

/// Work done at one pyramid level of a GPU solve.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct GpuLevelStats {
    /// Level width in pixels.
    pub width: u32,
    /// Level height in pixels.
    pub height: u32,
    /// All dispatches recorded for this level: building it (2 downsamples, below the finest level),
    /// upsampling the coarser flow (1, above the coarsest level), and per warp 1 warp + 1 gradient +
    /// `iterations` Jacobi dispatches.
    pub dispatches: u32,
    /// The Jacobi dispatches among them (`warps * iterations`; each covers all faces).
    pub jacobi_dispatches: u32,
}

/// What a GPU solve did: dispatches and host <-> GPU traffic.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct GpuSolveStats {
    /// Per pyramid level, finest first.
    pub levels: Vec<GpuLevelStats>,
    /// Total compute dispatches.
    pub dispatches: u32,
    /// Command buffers submitted (1 per solve).
    pub submissions: u32,
    /// Bytes written from the host: the two finest images, the weights and the parameter blocks.
    pub bytes_uploaded: u64,
    /// Bytes read back: the final flow only.
    pub bytes_downloaded: u64,
}

fn invalid(name: &'static str, message: String) -> Error {
    Error::InvalidOption { name, message }
}

fn count(factors: &[u32]) -> Result<usize> {
    let mut n: u64 = 1;
    for &f in factors {
        n = n.checked_mul(f as u64).ok_or(Error::TooLarge { what: "GPU buffer elements", actual: u64::MAX, limit: usize::MAX as u64 })?;
    }
    usize::try_from(n).map_err(|_| Error::TooLarge { what: "GPU buffer elements", actual: n, limit: usize::MAX as u64 })
}

fn check_len(name: &'static str, got: usize, want: usize) -> Result<()> {
    if got != want {
        return Err(invalid(name, format!("has {got} values, expected {want}")));
    }
    Ok(())
}

fn check_kernel_params(p: &KernelParams) -> Result<()> {
    if p.width == 0 || p.height == 0 || p.faces == 0 || p.channels == 0 {
        return Err(invalid(
            "kernel params",
            format!("width {}, height {}, faces {}, channels {} must all be positive", p.width, p.height, p.faces, p.channels),
        ));
    }
    Ok(())
}

fn check_resample_params(p: &ResampleParams) -> Result<()> {
    if p.src_width == 0 || p.src_height == 0 || p.dst_width == 0 || p.dst_height == 0 || p.planes == 0 {
        return Err(invalid("resample params", format!("all sizes must be positive: {p:?}")));
    }
    Ok(())
}

fn groups(n: u32) -> u32 {
    n.div_ceil(WORKGROUP_SIZE)
}

/// Buffer creation and bookkeeping shared by the solve and the single-kernel runs.
struct Recorder<'a> {
    ctx: &'a GpuContext,
    uploaded: u64,
    dispatches: u32,
}

impl<'a> Recorder<'a> {
    fn new(ctx: &'a GpuContext) -> Self {
        Self { ctx, uploaded: 0, dispatches: 0 }
    }

    fn check_groups(&self, x: u32, y: u32, z: u32) -> Result<()> {
        let max = self.ctx.device().limits().max_compute_workgroups_per_dimension;
        if x.max(y).max(z) > max {
            return Err(Error::Gpu(format!("dispatch of {x} x {y} x {z} workgroups exceeds the device's {max} per dimension")));
        }
        Ok(())
    }

    fn uniform<T: bytemuck::Pod>(&mut self, label: &str, value: &T) -> wgpu::Buffer {
        self.uniform_bytes(label, bytemuck::bytes_of(value))
    }

    fn uniform_bytes(&mut self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        self.uploaded += bytes.len() as u64;
        let buffer = self.ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.len() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.ctx.queue().write_buffer(&buffer, 0, bytes);
        buffer
    }

    fn storage_init(&mut self, label: &str, data: &[f32]) -> Result<wgpu::Buffer> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.ctx.check_storage_size(label, bytes.len() as u64)?;
        let buffer = self.storage(label, data.len())?;
        self.uploaded += bytes.len() as u64;
        self.ctx.queue().write_buffer(&buffer, 0, bytes);
        Ok(buffer)
    }

    fn storage(&mut self, label: &str, len: usize) -> Result<wgpu::Buffer> {
        let size = 4 * len.max(1) as u64;
        self.ctx.check_storage_size(label, size)?;
        Ok(self.ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }))
    }

    fn staging(&mut self, label: &str, len: usize) -> wgpu::Buffer {
        self.ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: 4 * len.max(1) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Binds `buffers` at bindings 0, 1, ... of group 0 of `pipeline` and records one dispatch.
    fn dispatch(&mut self, pass: &mut wgpu::ComputePass<'_>, pipeline: &wgpu::ComputePipeline, buffers: &[&wgpu::Buffer], wg: [u32; 3]) {
        let layout = pipeline.get_bind_group_layout(0);
        let entries: Vec<wgpu::BindGroupEntry<'_>> =
            buffers.iter().enumerate().map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() }).collect();
        let group = self.ctx.device().create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &layout, entries: &entries });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(wg[0], wg[1], wg[2]);
        self.dispatches += 1;
    }
}

/// Runs one kernel once: uploads `inputs`, binds `[uniform, inputs..., outputs...]`, dispatches `wg`
/// workgroups and reads the outputs (of `output_lens` values) back.
async fn run_single(
    ctx: &GpuContext,
    pick: fn(&Pipelines) -> &wgpu::ComputePipeline,
    uniform: &[u8],
    inputs: &[&[f32]],
    output_lens: &[usize],
    wg: [u32; 3],
) -> Result<Vec<Vec<f32>>> {
    ctx.check_alive()?;
    let pipes = ctx.pipelines().await?;
    let mut rec = Recorder::new(ctx);
    rec.check_groups(wg[0], wg[1], wg[2])?;
    let scope = ErrorScopes::push(ctx.device());
    let params = rec.uniform_bytes("params", uniform);
    let mut in_bufs = Vec::with_capacity(inputs.len());
    for data in inputs {
        in_bufs.push(rec.storage_init("kernel input", data)?);
    }
    let mut out_bufs = Vec::with_capacity(output_lens.len());
    let mut stagings = Vec::with_capacity(output_lens.len());
    for &n in output_lens {
        out_bufs.push(rec.storage("kernel output", n)?);
        stagings.push(rec.staging("kernel read-back", n));
    }
    let mut encoder = ctx.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("single kernel") });
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("single kernel"), timestamp_writes: None });
        let mut all: Vec<&wgpu::Buffer> = vec![&params];
        all.extend(in_bufs.iter());
        all.extend(out_bufs.iter());
        rec.dispatch(&mut pass, pick(&pipes), &all, wg);
    }
    for (b, s) in out_bufs.iter().zip(&stagings) {
        encoder.copy_buffer_to_buffer(b, 0, s, 0, b.size());
    }
    let submission = ctx.queue().submit([encoder.finish()]);
    scope.pop("single kernel dispatch").await?;
    let refs: Vec<&wgpu::Buffer> = stagings.iter().collect();
    let mut out = ctx.read_back(&refs, submission).await?;
    for (v, &n) in out.iter_mut().zip(output_lens) {
        v.truncate(n);
    }
    Ok(out)
}

/// One dispatch of `warp_step.wgsl` over all pixels and faces: returns `(warped0, warped1)`, image 0 sampled
/// at `x - s w` and image 1 at `x + (1 - s) w`, `s = params.warp_split` — the same as
/// [`crate::optical_flow::cpu::warp_step`] with `scale = -s` on `img0` and `1 - s` on `img1`.
///
/// `img0`, `img1`: faces x channels x height x width; `flow`: faces x 2 x height x width (pixels).
///
/// # Errors
/// [`Error::InvalidOption`] for inconsistent sizes; [`Error::Gpu`] for GPU failures.
pub async fn warp_step(ctx: &GpuContext, params: &KernelParams, img0: &[f32], img1: &[f32], flow: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
    check_kernel_params(params)?;
    let n_img = count(&[params.faces, params.channels, params.width, params.height])?;
    let n_flow = count(&[params.faces, 2, params.width, params.height])?;
    check_len("img0", img0.len(), n_img)?;
    check_len("img1", img1.len(), n_img)?;
    check_len("flow", flow.len(), n_flow)?;
    let wg = [groups(params.width), groups(params.height), params.faces];
    let mut out = run_single(ctx, |p| &p.warp, bytemuck::bytes_of(params), &[img0, img1, flow], &[n_img, n_img], wg).await?;
    let w1 = out.pop().unwrap_or_default();
    let w0 = out.pop().unwrap_or_default();
    Ok((w0, w1))
}

/// One dispatch of `gradient_step.wgsl`: the motion tensor (faces x 5 x height x width) of the warped images
/// `img0`, `img1` (faces x channels x height x width) linearised around `flow0` (faces x 2 x height x width),
/// with one weight per channel — the same as [`crate::optical_flow::cpu::gradient_step`] on every pixel.
///
/// # Errors
/// [`Error::InvalidOption`] for inconsistent sizes (`weights` needs at least `channels` values);
/// [`Error::Gpu`] for GPU failures.
pub async fn gradient_step(ctx: &GpuContext, params: &KernelParams, img0: &[f32], img1: &[f32], weights: &[f32], flow0: &[f32]) -> Result<Vec<f32>> {
    check_kernel_params(params)?;
    let n_img = count(&[params.faces, params.channels, params.width, params.height])?;
    let n_flow = count(&[params.faces, 2, params.width, params.height])?;
    check_len("img0", img0.len(), n_img)?;
    check_len("img1", img1.len(), n_img)?;
    check_len("flow0", flow0.len(), n_flow)?;
    let weights = channel_weights(weights, params.channels)?;
    let n_motion = count(&[params.faces, 5, params.width, params.height])?;
    let wg = [groups(params.width), groups(params.height), params.faces];
    let mut out = run_single(ctx, |p| &p.gradient, bytemuck::bytes_of(params), &[img0, img1, weights, flow0], &[n_motion], wg).await?;
    Ok(out.pop().unwrap_or_default())
}

/// One dispatch of `horn_schunck_step.wgsl` (one Jacobi iteration, all faces): the new flow from `motion`
/// (faces x 5 x height x width) and `flow_in` (faces x 2 x height x width) — the same as
/// [`crate::optical_flow::cpu::horn_schunck_step`] on every pixel.
///
/// # Errors
/// [`Error::InvalidOption`] for inconsistent sizes; [`Error::Gpu`] for GPU failures.
pub async fn horn_schunck_step(ctx: &GpuContext, params: &KernelParams, motion: &[f32], flow_in: &[f32]) -> Result<Vec<f32>> {
    check_kernel_params(params)?;
    let n_flow = count(&[params.faces, 2, params.width, params.height])?;
    let n_motion = count(&[params.faces, 5, params.width, params.height])?;
    check_len("motion", motion.len(), n_motion)?;
    check_len("flow_in", flow_in.len(), n_flow)?;
    let wg = [groups(params.width), groups(params.height), params.faces];
    let mut out = run_single(ctx, |p| &p.horn_schunck, bytemuck::bytes_of(params), &[motion, flow_in], &[n_flow], wg).await?;
    Ok(out.pop().unwrap_or_default())
}

/// One dispatch of `downsample_step.wgsl`: `params.planes` planes of `src_width x src_height` (`src`) box
/// downsampled to `dst_width x dst_height` — the same as [`crate::optical_flow::cpu::downsample_step`].
///
/// # Errors
/// [`Error::InvalidOption`] for inconsistent sizes; [`Error::Gpu`] for GPU failures.
pub async fn downsample_step(ctx: &GpuContext, params: &ResampleParams, src: &[f32]) -> Result<Vec<f32>> {
    check_resample_params(params)?;
    check_len("src", src.len(), count(&[params.planes, params.src_width, params.src_height])?)?;
    let n_dst = count(&[params.planes, params.dst_width, params.dst_height])?;
    let wg = [groups(params.dst_width), groups(params.dst_height), params.planes];
    let mut out = run_single(ctx, |p| &p.downsample, bytemuck::bytes_of(params), &[src], &[n_dst], wg).await?;
    Ok(out.pop().unwrap_or_default())
}

/// One dispatch of `upsample_flow_step.wgsl`: a flow of `params.planes = 2 faces` planes upsampled from
/// `src_width x src_height` to `dst_width x dst_height` and rescaled to fine pixels — the same as
/// [`crate::optical_flow::cpu::upsample_flow_step`].
///
/// # Errors
/// [`Error::InvalidOption`] for inconsistent sizes; [`Error::Gpu`] for GPU failures.
pub async fn upsample_flow_step(ctx: &GpuContext, params: &ResampleParams, src: &[f32]) -> Result<Vec<f32>> {
    check_resample_params(params)?;
    check_len("src", src.len(), count(&[params.planes, params.src_width, params.src_height])?)?;
    let n_dst = count(&[params.planes, params.dst_width, params.dst_height])?;
    let wg = [groups(params.dst_width), groups(params.dst_height), params.planes];
    let mut out = run_single(ctx, |p| &p.upsample, bytemuck::bytes_of(params), &[src], &[n_dst], wg).await?;
    Ok(out.pop().unwrap_or_default())
}

fn channel_weights(weights: &[f32], channels: u32) -> Result<&[f32]> {
    let c = channels as usize;
    if weights.len() < c {
        return Err(invalid("weights", format!("has {} values, one per channel needs {c}", weights.len())));
    }
    Ok(&weights[..c])
}

fn check_stack(name: &'static str, s: &ImageStack) -> Result<usize> {
    if s.width == 0 || s.height == 0 || s.faces == 0 || s.channels == 0 {
        return Err(invalid(name, format!("{} x {} pixels, {} faces, {} channels: all must be positive", s.width, s.height, s.faces, s.channels)));
    }
    let n = count(&[s.faces, s.channels, s.width, s.height])?;
    check_len(name, s.data.len(), n)?;
    Ok(n)
}

/// The pyramid's level sizes, finest first, exactly as [`crate::optical_flow::solve_flow`] builds them.
fn level_dims(width: u32, height: u32, levels: usize) -> Vec<(u32, u32)> {
    let mut dims = vec![(width, height)];
    while dims.len() < levels.max(1) {
        let (w, h) = dims[dims.len() - 1];
        if w < 8 || h < 8 {
            break;
        }
        dims.push((w.div_ceil(2).max(1), h.div_ceil(2).max(1)));
    }
    dims
}

/// [`solve_flow_gpu`] that also returns what the GPU did ([`GpuSolveStats`]).
///
/// # Errors
/// As [`solve_flow_gpu`].
pub async fn solve_flow_gpu_with_stats(
    ctx: &GpuContext,
    img0: &ImageStack,
    img1: &ImageStack,
    weights: &[f32],
    settings: &SolveSettings,
) -> Result<(Vec<f32>, GpuSolveStats)> {
    let n_img = check_stack("img0", img0)?;
    check_stack("img1", img1)?;
    if (img0.width, img0.height, img0.faces, img0.channels) != (img1.width, img1.height, img1.faces, img1.channels) {
        return Err(invalid(
            "img1",
            format!(
                "shape {}x{}x{}x{} differs from img0's {}x{}x{}x{}",
                img1.faces, img1.channels, img1.height, img1.width, img0.faces, img0.channels, img0.height, img0.width
            ),
        ));
    }
    let (faces, channels) = (img0.faces, img0.channels);
    let weights = channel_weights(weights, channels)?;
    ctx.check_alive()?;
    let pipes = ctx.pipelines().await?;
    let dims = level_dims(img0.width, img0.height, settings.pyramid_levels);
    let n_levels = dims.len();
    let (fw, fh) = dims[0];
    let n_flow = count(&[faces, 2, fw, fh])?;
    let n_motion = count(&[faces, 5, fw, fh])?;
    let mut rec = Recorder::new(ctx);
    // The widest z extent: downsampling dispatches faces x channels planes.
    rec.check_groups(groups(fw), groups(fh), faces.saturating_mul(channels).max(2 * faces))?;
    for (what, n) in [("image stack", n_img), ("flow", n_flow), ("motion tensor", n_motion)] {
        ctx.check_storage_size(what, 4 * n as u64)?;
    }

    let scope = ErrorScopes::push(ctx.device());
    // Images: the finest level uploaded once, coarser levels built on the GPU.
    let mut levels0 = vec![rec.storage_init("img0 level 0", &img0.data)?];
    let mut levels1 = vec![rec.storage_init("img1 level 0", &img1.data)?];
    for (l, &(w, h)) in dims.iter().enumerate().skip(1) {
        let n = count(&[faces, channels, w, h])?;
        levels0.push(rec.storage(&format!("img0 level {l}"), n)?);
        levels1.push(rec.storage(&format!("img1 level {l}"), n)?);
    }
    let weights_buf = rec.storage_init("weights", weights)?;
    let warped0 = rec.storage("warped img0", n_img)?;
    let warped1 = rec.storage("warped img1", n_img)?;
    let motion = rec.storage("motion tensor", n_motion)?;
    let flows = [rec.storage("flow A", n_flow)?, rec.storage("flow B", n_flow)?];
    let staging = rec.staging("flow read-back", n_flow);
    let kernel_params: Vec<wgpu::Buffer> = dims
        .iter()
        .map(|&(w, h)| {
            let p = KernelParams {
                width: w,
                height: h,
                faces,
                channels,
                alpha2: settings.alpha2,
                omega: settings.omega,
                warp_split: settings.warp_split,
                _pad: 0,
            };
            rec.uniform("kernel params", &p)
        })
        .collect();
    // down_params[l - 1]: level l - 1 -> l (images); up_params[l]: level l + 1 -> l (flow).
    let mut down_params = Vec::new();
    let mut up_params = Vec::new();
    for l in 0..n_levels.saturating_sub(1) {
        let (fine, coarse) = (dims[l], dims[l + 1]);
        let down = ResampleParams { src_width: fine.0, src_height: fine.1, dst_width: coarse.0, dst_height: coarse.1, planes: faces * channels, _pad: [0; 3] };
        let up = ResampleParams { src_width: coarse.0, src_height: coarse.1, dst_width: fine.0, dst_height: fine.1, planes: 2 * faces, _pad: [0; 3] };
        down_params.push(rec.uniform("downsample params", &down));
        up_params.push(rec.uniform("upsample params", &up));
    }

    let mut level_stats: Vec<GpuLevelStats> = dims.iter().map(|&(width, height)| GpuLevelStats { width, height, ..Default::default() }).collect();
    let mut encoder = ctx.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("solve_flow_gpu") });
    // The coarsest level starts from zero flow in buffer A.
    encoder.clear_buffer(&flows[0], 0, None);
    let mut cur = 0usize;
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("solve_flow_gpu"), timestamp_writes: None });
        for l in 1..n_levels {
            let (w, h) = dims[l];
            let wg = [groups(w), groups(h), faces * channels];
            let before = rec.dispatches;
            rec.dispatch(&mut pass, &pipes.downsample, &[&down_params[l - 1], &levels0[l - 1], &levels0[l]], wg);
            rec.dispatch(&mut pass, &pipes.downsample, &[&down_params[l - 1], &levels1[l - 1], &levels1[l]], wg);
            level_stats[l].dispatches += rec.dispatches - before;
        }
        for l in (0..n_levels).rev() {
            let (w, h) = dims[l];
            let before = rec.dispatches;
            if l + 1 < n_levels {
                rec.dispatch(&mut pass, &pipes.upsample, &[&up_params[l], &flows[cur], &flows[1 - cur]], [groups(w), groups(h), 2 * faces]);
                cur = 1 - cur;
            }
            let wg = [groups(w), groups(h), faces];
            for _ in 0..settings.warps.max(1) {
                rec.dispatch(&mut pass, &pipes.warp, &[&kernel_params[l], &levels0[l], &levels1[l], &flows[cur], &warped0, &warped1], wg);
                rec.dispatch(&mut pass, &pipes.gradient, &[&kernel_params[l], &warped0, &warped1, &weights_buf, &flows[cur], &motion], wg);
                for _ in 0..settings.iterations {
                    rec.dispatch(&mut pass, &pipes.horn_schunck, &[&kernel_params[l], &motion, &flows[cur], &flows[1 - cur]], wg);
                    cur = 1 - cur;
                    level_stats[l].jacobi_dispatches += 1;
                }
            }
            level_stats[l].dispatches += rec.dispatches - before;
        }
    }
    let flow_bytes = 4 * n_flow as u64;
    encoder.copy_buffer_to_buffer(&flows[cur], 0, &staging, 0, flow_bytes);
    let submission = ctx.queue().submit([encoder.finish()]);
    scope.pop("solve_flow_gpu").await?;
    let mut out = ctx.read_back(&[&staging], submission).await?;
    let mut flow = out.pop().unwrap_or_default();
    flow.truncate(n_flow);
    let stats = GpuSolveStats { levels: level_stats, dispatches: rec.dispatches, submissions: 1, bytes_uploaded: rec.uploaded, bytes_downloaded: flow_bytes };
    Ok((flow, stats))
}

/// Horn-Schunck flow from `img0` to `img1` on the GPU: the same pyramid, warps and Jacobi iterations as
/// [`crate::optical_flow::solve_flow`] (see it for `settings` and the result's meaning), in one command
/// buffer. The two stacks are uploaded once, coarser levels are built on the GPU, every kernel covers all
/// faces (and channels) in one dispatch, the flow ping-pongs between two GPU buffers, and only the final
/// flow is read back.
///
/// Returns the flow at the finest level, faces x 2 x height x width (`[face][component][y][x]`, pixels).
/// Agrees with the CPU solve up to f32 rounding (fused multiply-adds, GPU division); see `tests/gpu.rs`.
///
/// # Errors
/// - [`Error::InvalidOption`]: the stacks differ in shape, a size is zero, `data` has the wrong length, or
///   `weights` has fewer than `channels` values;
/// - [`Error::Gpu`]: a buffer beyond the device's `max_storage_buffer_binding_size`, a validation or
///   out-of-memory error (caught by error scopes), a lost device, or a GPU that did not finish within the
///   context's poll timeout. Callers may fall back to the CPU solve on any of these.
pub async fn solve_flow_gpu(ctx: &GpuContext, img0: &ImageStack, img1: &ImageStack, weights: &[f32], settings: &SolveSettings) -> Result<Vec<f32>> {
    solve_flow_gpu_with_stats(ctx, img0, img1, weights, settings).await.map(|(flow, _)| flow)
}

/// Blocking [`solve_flow_gpu`] (native only; runs the future with `pollster`).
///
/// # Errors
/// As [`solve_flow_gpu`].
#[cfg(not(target_arch = "wasm32"))]
pub fn solve_flow_gpu_blocking(ctx: &GpuContext, img0: &ImageStack, img1: &ImageStack, weights: &[f32], settings: &SolveSettings) -> Result<Vec<f32>> {
    pollster::block_on(solve_flow_gpu(ctx, img0, img1, weights, settings))
}
