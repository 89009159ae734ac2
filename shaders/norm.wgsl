// Normalisation: layer norm over the last axis (one workgroup per row, two-pass mean and
// variance reduced in workgroup memory) and the per-channel affine of a folded batch norm.

struct Params {
    rows: u32,
    cols: u32,
    inner: u32,
    eps: f32,
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> gamma: array<f32>;
@group(0) @binding(2) var<storage, read> beta: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(256)
fn layer_norm(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let row = linear_workgroup(wid, nwg);
    if (row >= p.rows) { return; }
    let base = row * p.cols;
    var s = 0.0;
    for (var j = lid; j < p.cols; j += 256u) { s += x[base + j]; }
    let mean = workgroup_sum(lid, s) / f32(p.cols);
    var q = 0.0;
    for (var j = lid; j < p.cols; j += 256u) {
        let d = x[base + j] - mean;
        q += d * d;
    }
    let inv = inverseSqrt(workgroup_sum(lid, q) / f32(p.cols) + p.eps);
    for (var j = lid; j < p.cols; j += 256u) {
        y[base + j] = (x[base + j] - mean) * inv * gamma[j] + beta[j];
    }
}

// y = x * gamma[c] + beta[c] for x [N, C, inner]; `rows` holds the element count, `cols` C.
@compute @workgroup_size(256)
fn batch_norm(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.rows) { return; }
    let c = (i / p.inner) % p.cols;
    y[i] = x[i] * gamma[c] + beta[c];
}
