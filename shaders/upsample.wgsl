// Resize of NCHW planes with PyTorch's index rules (F.interpolate with size=): nearest takes
// floor(dst * in / out); bilinear uses align_corners=False half-pixel centres clamped at 0.

struct Params {
    planes: u32,
    ih: u32,
    iw: u32,
    oh: u32,
    ow: u32,
    bilinear: u32,
    scale_h: f32,
    scale_w: f32,
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

@compute @workgroup_size(256)
fn resize(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.planes * p.oh * p.ow) { return; }
    let ox = i % p.ow;
    let oy = (i / p.ow) % p.oh;
    let base = (i / (p.ow * p.oh)) * p.ih * p.iw;
    if (p.bilinear == 0u) {
        let iy = min(u32(floor(f32(oy) * p.scale_h)), p.ih - 1u);
        let ix = min(u32(floor(f32(ox) * p.scale_w)), p.iw - 1u);
        y[i] = x[base + iy * p.iw + ix];
        return;
    }
    let ty = taps(oy, p.scale_h, p.ih);
    let tx = taps(ox, p.scale_w, p.iw);
    let y0 = u32(ty.x) * p.iw;
    let y1 = u32(ty.y) * p.iw;
    let x0 = u32(tx.x);
    let x1 = u32(tx.y);
    let ly = ty.z;
    let lx = tx.z;
    y[i] = (1.0 - ly) * ((1.0 - lx) * x[base + y0 + x0] + lx * x[base + y0 + x1])
         + ly * ((1.0 - lx) * x[base + y1 + x0] + lx * x[base + y1 + x1]);
}
