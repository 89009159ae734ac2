// Softmax over the last axis: one workgroup per row, max and sum reduced in workgroup memory.

struct Params {
    rows: u32,
    cols: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;

@compute @workgroup_size(256)
fn softmax(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let row = linear_workgroup(wid, nwg);
    if (row >= p.rows) { return; }
    let base = row * p.cols;
    var m = -3.4028235e38;
    for (var j = lid; j < p.cols; j += 256u) { m = max(m, x[base + j]); }
    let row_max = workgroup_max(lid, m);
    var sum = 0.0;
    for (var j = lid; j < p.cols; j += 256u) { sum += exp(x[base + j] - row_max); }
    let inv = 1.0 / workgroup_sum(lid, sum);
    for (var j = lid; j < p.cols; j += 256u) { y[base + j] = exp(x[base + j] - row_max) * inv; }
}
