//! Plain-old-data parameter blocks shared by the CPU reference kernels ([`super::cpu`]) and their WGSL twins.
//!
//! Keep in sync with `gpu/horn_schunck_step.wgsl` (and the other `*.wgsl` kernels): every field is a 4-byte
//! `f32`/`u32`, the structs are `#[repr(C)]` and padded to a multiple of 16 bytes so that they can be uploaded
//! as a uniform buffer unchanged (they are meant to become `bytemuck::Pod`).

/// Parameters of the per-pixel kernels that work on one pyramid level
/// ([`super::cpu::gradient_step`], [`super::cpu::horn_schunck_step`], [`super::cpu::warp_step`]).
///
/// Buffer layouts (all `f32`, row-major, contiguous):
/// - images: `[face][channel][y][x]`, `faces * channels * height * width` values;
/// - flow: `[face][component][y][x]` with component 0 = x (columns), 1 = y (rows), in pixels of this level;
/// - motion tensor: `[face][entry][y][x]`, 5 entries `J11 = sum w Ix^2, J12 = sum w Ix Iy, J22 = sum w Iy^2,
///   b1 = sum w Ix It', b2 = sum w Iy It'` (see [`super::cpu::gradient_step`]).
///
/// Keep in sync with horn_schunck_step.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KernelParams {
    /// Image width in pixels (columns).
    pub width: u32,
    /// Image height in pixels (rows).
    pub height: u32,
    /// Number of images (6 cube faces, or 1 equirectangular image).
    pub faces: u32,
    /// Number of signal channels per image.
    pub channels: u32,
    /// Horn-Schunck smoothness weight `alpha^2` (intensity^2 units; channels are normalised to unit variance).
    pub alpha2: f32,
    /// Relaxation factor of the Jacobi update: `w <- (1 - omega) w + omega w_jacobi`; 1 = plain Jacobi.
    pub omega: f32,
    /// Share `s` of the current flow `w0` carried by image 0 when warping: image 0 is sampled at `x - s w0`,
    /// image 1 at `x + (1 - s) w0` (see [`super::cpu::warp_step`]); 0.5 = symmetric, 0 = one-sided.
    pub warp_split: f32,
    /// Padding to 32 bytes (must be 0).
    pub _pad: u32,
}

/// Parameters of the resampling kernels ([`super::cpu::downsample_step`], [`super::cpu::upsample_flow_step`]).
///
/// Buffers are sets of `planes` images of `src_width x src_height` (input) and `dst_width x dst_height`
/// (output), plane-major. Keep in sync with horn_schunck_step.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResampleParams {
    /// Input width in pixels.
    pub src_width: u32,
    /// Input height in pixels.
    pub src_height: u32,
    /// Output width in pixels.
    pub dst_width: u32,
    /// Output height in pixels.
    pub dst_height: u32,
    /// Number of planes (faces x channels for images, faces x 2 for flows).
    pub planes: u32,
    /// Padding to 32 bytes (must be 0).
    pub _pad: [u32; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_uniform_friendly() {
        assert_eq!(std::mem::size_of::<KernelParams>(), 32);
        assert_eq!(std::mem::size_of::<ResampleParams>(), 32);
        assert_eq!(std::mem::align_of::<KernelParams>(), 4);
    }
}
