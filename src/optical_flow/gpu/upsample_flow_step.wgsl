// Twin of `optical_flow::cpu::upsample_flow_step`: bilinear upsampling of a flow to a finer level. Plane
// = 2 face + component; the coarse flow is sampled at the fine pixel centre (cpu::bilinear) and rescaled to
// fine pixels (component 0 by dst_width / src_width, component 1 by dst_height / src_height).
// Dispatch: (ceil(dst_width / 8), ceil(dst_height / 8), planes = 2 faces).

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

// cpu::bilinear of plane `plane` of `src` (src_width x src_height) at (fx, fy).
fn bilinear(plane: u32, fx_in: f32, fy_in: f32) -> f32 {
    let w = params.src_width;
    let h = params.src_height;
    let fx = clamp(fx_in, 0.0, f32(w - 1u));
    let fy = clamp(fy_in, 0.0, f32(h - 1u));
    let x0 = floor(fx);
    let y0 = floor(fy);
    let tx = fx - x0;
    let ty = fy - y0;
    let xi = i32(x0);
    let yi = i32(y0);
    let xa = u32(clamp(xi, 0, i32(w) - 1));
    let xb = u32(clamp(xi + 1, 0, i32(w) - 1));
    let ya = u32(clamp(yi, 0, i32(h) - 1));
    let yb = u32(clamp(yi + 1, 0, i32(h) - 1));
    let base = plane * (w * h);
    let v00 = src[base + ya * w + xa];
    let v10 = src[base + ya * w + xb];
    let v01 = src[base + yb * w + xa];
    let v11 = src[base + yb * w + xb];
    let top = v00 + (v10 - v00) * tx;
    let bot = v01 + (v11 - v01) * tx;
    return top + (bot - top) * ty;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let plane = gid.z;
    if x >= params.dst_width || y >= params.dst_height || plane >= params.planes {
        return;
    }
    let sx = f32(params.src_width) / f32(params.dst_width);
    let sy = f32(params.src_height) / f32(params.dst_height);
    let fx = (f32(x) + 0.5) * sx - 0.5;
    let fy = (f32(y) + 0.5) * sy - 0.5;
    let v = bilinear(plane, fx, fy);
    var scale = 1.0 / sy;
    if plane % 2u == 0u {
        scale = 1.0 / sx;
    }
    let dbase = plane * (params.dst_width * params.dst_height);
    dst[dbase + y * params.dst_width + x] = v * scale;
}
