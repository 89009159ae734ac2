// Elementwise kernels: activations and broadcasting binary ops (rank <= 8).

struct Params {
    n: u32,
    op: u32,
    rank: u32,
    _pad: u32,
    dims: array<vec4<u32>, 2>,
    a_strides: array<vec4<u32>, 2>,
    b_strides: array<vec4<u32>, 2>,
}

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> b: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;
@group(0) @binding(3) var<uniform> p: Params;

@compute @workgroup_size(256)
fn unary(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.n) { return; }
    out[i] = activate(a[i], p.op);
}

@compute @workgroup_size(256)
fn binary(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.n) { return; }
    var rem = i;
    var ia = 0u;
    var ib = 0u;
    for (var d = i32(p.rank) - 1; d >= 0; d--) {
        let du = u32(d);
        let size = slot(p.dims, du);
        let c = rem % size;
        rem = rem / size;
        ia += c * slot(p.a_strides, du);
        ib += c * slot(p.b_strides, du);
    }
    let x = a[ia];
    let y = b[ib];
    if (p.op == 0u) {
        out[i] = x + y;
    } else {
        out[i] = x * y;
    }
}
