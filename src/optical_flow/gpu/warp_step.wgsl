// Twin of `optical_flow::cpu::warp_step`, both images in one dispatch:
//   out0[face][k][y][x] = image0(face, k, x - s u, y - s v),
//   out1[face][k][y][x] = image1(face, k, x + (1 - s) u, y + (1 - s) v),
// s = params.warp_split, (u, v) = flow(face, x, y); bilinear, clamped to the border (cpu::bilinear).
// Layouts: images / outputs [face][channel][y][x], flow [face][component][y][x].
// Dispatch: (ceil(width / 8), ceil(height / 8), faces).

// Keep in sync with params.rs `KernelParams` (32 bytes).
struct KernelParams {
    width: u32,
    height: u32,
    faces: u32,
    channels: u32,
    alpha2: f32,
    omega: f32,
    warp_split: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: KernelParams;
@group(0) @binding(1) var<storage, read> image0: array<f32>;
@group(0) @binding(2) var<storage, read> image1: array<f32>;
@group(0) @binding(3) var<storage, read> flow: array<f32>;
@group(0) @binding(4) var<storage, read_write> out0: array<f32>;
@group(0) @binding(5) var<storage, read_write> out1: array<f32>;

fn fetch(which: u32, i: u32) -> f32 {
    if which == 0u {
        return image0[i];
    }
    return image1[i];
}

// cpu::bilinear of plane `plane` of image `which` at (fx, fy).
fn bilinear(which: u32, plane: u32, fx_in: f32, fy_in: f32) -> f32 {
    let w = params.width;
    let h = params.height;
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
    let v00 = fetch(which, base + ya * w + xa);
    let v10 = fetch(which, base + ya * w + xb);
    let v01 = fetch(which, base + yb * w + xa);
    let v11 = fetch(which, base + yb * w + xb);
    let top = v00 + (v10 - v00) * tx;
    let bot = v01 + (v11 - v01) * tx;
    return top + (bot - top) * ty;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let face = gid.z;
    if x >= params.width || y >= params.height || face >= params.faces {
        return;
    }
    let npix = params.width * params.height;
    let idx = y * params.width + x;
    let fbase = face * 2u * npix;
    let u = flow[fbase + idx];
    let v = flow[fbase + npix + idx];
    let s0 = -params.warp_split;
    let s1 = 1.0 - params.warp_split;
    let fx0 = f32(x) + s0 * u;
    let fy0 = f32(y) + s0 * v;
    let fx1 = f32(x) + s1 * u;
    let fy1 = f32(y) + s1 * v;
    for (var k = 0u; k < params.channels; k = k + 1u) {
        let plane = face * params.channels + k;
        out0[plane * npix + idx] = bilinear(0u, plane, fx0, fy0);
        out1[plane * npix + idx] = bilinear(1u, plane, fx1, fy1);
    }
}
