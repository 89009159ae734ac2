// torchvision roi_align forward: one thread per output bin; rois [K, 5] = (batch, x1, y1, x2, y2).

struct Params {
    k: u32,
    c: u32,
    h: u32,
    w: u32,
    oh: u32,
    ow: u32,
    sampling: u32,
    aligned: u32,
    spatial_scale: f32,
    batch: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> rois: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

fn bilinear(base: u32, yy: f32, xx: f32) -> f32 {
    var fy = yy;
    var fx = xx;
    if (fy < -1.0 || fy > f32(p.h) || fx < -1.0 || fx > f32(p.w)) { return 0.0; }
    fy = max(fy, 0.0);
    fx = max(fx, 0.0);
    var y0 = u32(fy);
    var x0 = u32(fx);
    var y1 = y0 + 1u;
    var x1 = x0 + 1u;
    if (y0 >= p.h - 1u) { y0 = p.h - 1u; y1 = y0; fy = f32(y0); }
    if (x0 >= p.w - 1u) { x0 = p.w - 1u; x1 = x0; fx = f32(x0); }
    let ly = fy - f32(y0);
    let lx = fx - f32(x0);
    let hy = 1.0 - ly;
    let hx = 1.0 - lx;
    return hy * hx * x[base + y0 * p.w + x0] + hy * lx * x[base + y0 * p.w + x1]
         + ly * hx * x[base + y1 * p.w + x0] + ly * lx * x[base + y1 * p.w + x1];
}

@compute @workgroup_size(256)
fn roi_align(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.k * p.c * p.oh * p.ow) { return; }
    let px = i % p.ow;
    let py = (i / p.ow) % p.oh;
    let ch = (i / (p.ow * p.oh)) % p.c;
    let k = i / (p.ow * p.oh * p.c);
    let b = u32(rois[k * 5u]);
    if (b >= p.batch) { y[i] = 0.0; return; }
    var offset = 0.0;
    if (p.aligned == 1u) { offset = 0.5; }
    let x1 = rois[k * 5u + 1u] * p.spatial_scale - offset;
    let y1 = rois[k * 5u + 2u] * p.spatial_scale - offset;
    let x2 = rois[k * 5u + 3u] * p.spatial_scale - offset;
    let y2 = rois[k * 5u + 4u] * p.spatial_scale - offset;
    var rw = x2 - x1;
    var rh = y2 - y1;
    if (p.aligned == 0u) {
        rw = max(rw, 1.0);
        rh = max(rh, 1.0);
    }
    let bh = rh / f32(p.oh);
    let bw = rw / f32(p.ow);
    var gh = p.sampling;
    var gw = p.sampling;
    if (p.sampling == 0u) {
        gh = u32(ceil(rh / f32(p.oh)));
        gw = u32(ceil(rw / f32(p.ow)));
    }
    let count = f32(max(gh * gw, 1u));
    let base = (b * p.c + ch) * p.h * p.w;
    var sum = 0.0;
    for (var iy = 0u; iy < gh; iy++) {
        let yy = y1 + f32(py) * bh + (f32(iy) + 0.5) * bh / f32(gh);
        for (var ix = 0u; ix < gw; ix++) {
            let xx = x1 + f32(px) * bw + (f32(ix) + 0.5) * bw / f32(gw);
            sum += bilinear(base, yy, xx);
        }
    }
    y[i] = sum / count;
}
