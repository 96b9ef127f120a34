// Twin of `optical_flow::cpu::gradient_step`: the motion tensor of one pixel from the two warped images,
//   g_k = mean of the central-difference gradients of img0 and img1 (one-sided at borders),
//   It_k = img1 - img0 - g_k . w0,
//   motion[face][0..5][y][x] = (sum c_k gx^2, sum c_k gx gy, sum c_k gy^2, sum c_k gx It, sum c_k gy It).
// Layouts: images [face][channel][y][x], flow0 [face][component][y][x], motion [face][5][y][x],
// weights: one per channel. Dispatch: (ceil(width / 8), ceil(height / 8), faces).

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
@group(0) @binding(1) var<storage, read> img0: array<f32>;
@group(0) @binding(2) var<storage, read> img1: array<f32>;
@group(0) @binding(3) var<storage, read> weights: array<f32>;
@group(0) @binding(4) var<storage, read> flow0: array<f32>;
@group(0) @binding(5) var<storage, read_write> motion: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    let face = gid.z;
    let w = params.width;
    let h = params.height;
    if x >= w || y >= h || face >= params.faces {
        return;
    }
    let npix = w * h;
    let idx = y * w + x;
    let xm = u32(clamp(i32(x) - 1, 0, i32(w) - 1));
    let xp = u32(clamp(i32(x) + 1, 0, i32(w) - 1));
    let ym = u32(clamp(i32(y) - 1, 0, i32(h) - 1));
    let yp = u32(clamp(i32(y) + 1, 0, i32(h) - 1));
    let dx = f32(max(i32(xp) - i32(xm), 1));
    let dy = f32(max(i32(yp) - i32(ym), 1));
    let fbase = face * 2u * npix;
    let u0 = flow0[fbase + idx];
    let v0 = flow0[fbase + npix + idx];
    var j11 = 0.0;
    var j12 = 0.0;
    var j22 = 0.0;
    var b1 = 0.0;
    var b2 = 0.0;
    for (var k = 0u; k < params.channels; k = k + 1u) {
        let c = weights[k];
        if c == 0.0 {
            continue;
        }
        let base = (face * params.channels + k) * npix;
        let gx = 0.5 * ((img0[base + y * w + xp] - img0[base + y * w + xm]) + (img1[base + y * w + xp] - img1[base + y * w + xm])) / dx;
        let gy = 0.5 * ((img0[base + yp * w + x] - img0[base + ym * w + x]) + (img1[base + yp * w + x] - img1[base + ym * w + x])) / dy;
        let it = img1[base + idx] - img0[base + idx] - (gx * u0 + gy * v0);
        j11 = j11 + c * gx * gx;
        j12 = j12 + c * gx * gy;
        j22 = j22 + c * gy * gy;
        b1 = b1 + c * gx * it;
        b2 = b2 + c * gy * it;
    }
    let mbase = face * 5u * npix;
    motion[mbase + idx] = j11;
    motion[mbase + npix + idx] = j12;
    motion[mbase + 2u * npix + idx] = j22;
    motion[mbase + 3u * npix + idx] = b1;
    motion[mbase + 4u * npix + idx] = b2;
}
