// Twin of `optical_flow::cpu::horn_schunck_step` / `horn_schunck_pixel`: one Jacobi iteration of
// multi-channel Horn-Schunck,
//   w = (1 - omega) w_in + omega (J + alpha2 I)^-1 (alpha2 wbar - b'),
// wbar the 4-neighbour mean of flow_in (Neumann borders); when det(J + alpha2 I) <= 0, w_jacobi = wbar.
// Layouts: motion [face][5][y][x], flows [face][component][y][x]. All faces in one dispatch:
// (ceil(width / 8), ceil(height / 8), faces).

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
@group(0) @binding(1) var<storage, read> motion: array<f32>;
@group(0) @binding(2) var<storage, read> flow_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> flow_out: array<f32>;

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
    let fbase = face * 2u * npix;
    let row = y * w;
    let p0 = fbase;
    let p1 = fbase + npix;
    let mean0 = 0.25 * (flow_in[p0 + row + xm] + flow_in[p0 + row + xp] + flow_in[p0 + ym * w + x] + flow_in[p0 + yp * w + x]);
    let mean1 = 0.25 * (flow_in[p1 + row + xm] + flow_in[p1 + row + xp] + flow_in[p1 + ym * w + x] + flow_in[p1 + yp * w + x]);
    let cur0 = flow_in[p0 + idx];
    let cur1 = flow_in[p1 + idx];
    let mbase = face * 5u * npix;
    let j11 = motion[mbase + idx];
    let j12 = motion[mbase + npix + idx];
    let j22 = motion[mbase + 2u * npix + idx];
    let b1 = motion[mbase + 3u * npix + idx];
    let b2 = motion[mbase + 4u * npix + idx];
    let a = params.alpha2;
    let r1 = a * mean0 - b1;
    let r2 = a * mean1 - b2;
    let m11 = j11 + a;
    let m22 = j22 + a;
    let det = m11 * m22 - j12 * j12;
    var s1 = mean0;
    var s2 = mean1;
    if det > 0.0 {
        s1 = (m22 * r1 - j12 * r2) / det;
        s2 = (m11 * r2 - j12 * r1) / det;
    }
    flow_out[p0 + idx] = cur0 + params.omega * (s1 - cur0);
    flow_out[p1 + idx] = cur1 + params.omega * (s2 - cur1);
}
