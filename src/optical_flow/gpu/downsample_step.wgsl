// Twin of `optical_flow::cpu::downsample_step`: 2 x 2 box downsampling, the mean of the input pixels
// (2x + i, 2y + j), i, j in {0, 1}, clamped to the input (odd sizes repeat the last row / column).
// Buffers: `planes` images, plane-major. Dispatch: (ceil(dst_width / 8), ceil(dst_height / 8), planes).

// Keep in sync with params.rs `ResampleParams` (32 bytes; `_pad: [u32; 3]` is spelled as three fields
// because uniform arrays need a 16-byte stride).
struct ResampleParams {
    src_width: u32,
    src_height: u32,
    dst_width: u32,
    dst_height: u32,
    planes: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: ResampleParams;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let plane = gid.z;
    if x >= params.dst_width || y >= params.dst_height || plane >= params.planes {
        return;
    }
    let sw = params.src_width;
    let sh = params.src_height;
    let sbase = plane * (sw * sh);
    var acc = 0.0;
    for (var j = 0u; j < 2u; j = j + 1u) {
        for (var i = 0u; i < 2u; i = i + 1u) {
            let sx = min(2u * x + i, sw - 1u);
            let sy = min(2u * y + j, sh - 1u);
            acc = acc + src[sbase + sy * sw + sx];
        }
    }
    let dbase = plane * (params.dst_width * params.dst_height);
    dst[dbase + y * params.dst_width + x] = 0.25 * acc;
}
