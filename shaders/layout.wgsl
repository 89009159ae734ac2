// Data movement: a strided copy between two strided views (permute, slice, concat), constant
// padding and a row gather. Rank <= 8.

struct Params {
    n: u32,
    rank: u32,
    src_offset: u32,
    dst_offset: u32,
    dims: array<vec4<u32>, 2>,
    src_strides: array<vec4<u32>, 2>,
    dst_strides: array<vec4<u32>, 2>,
    pad_before: array<vec4<u32>, 2>,
    pad_after: array<vec4<u32>, 2>,
    value: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read> src: array<f32>;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
@group(0) @binding(2) var<uniform> p: Params;
@group(0) @binding(3) var<storage, read> rows: array<f32>;

// Copies the `dims`-shaped view of src (src_offset, src_strides) into dst (dst_offset, dst_strides).
@compute @workgroup_size(256)
fn strided_copy(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.n) { return; }
    var rem = i;
    var s = p.src_offset;
    var d = p.dst_offset;
    for (var a = i32(p.rank) - 1; a >= 0; a--) {
        let au = u32(a);
        let size = slot(p.dims, au);
        let c = rem % size;
        rem = rem / size;
        s += c * slot(p.src_strides, au);
        d += c * slot(p.dst_strides, au);
    }
    dst[d] = src[s];
}

// dst (contiguous, shape `dims`) = src (contiguous, strides `src_strides`) shifted by pad_before,
// `value` outside.
@compute @workgroup_size(256)
fn pad(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.n) { return; }
    var rem = i;
    var s = 0u;
    var inside = true;
    for (var a = i32(p.rank) - 1; a >= 0; a--) {
        let au = u32(a);
        let size = slot(p.dims, au);
        let c = rem % size;
        rem = rem / size;
        let before = slot(p.pad_before, au);
        let src_size = size - before - slot(p.pad_after, au);
        if (c < before || c >= before + src_size) {
            inside = false;
        } else {
            s += (c - before) * slot(p.src_strides, au);
        }
    }
    if (inside) {
        dst[i] = src[s];
    } else {
        dst[i] = p.value;
    }
}

// dst[i, ...] = src[rows[i], ...] with `src_offset` elements per row (rows hold exact integers).
@compute @workgroup_size(256)
fn gather_rows(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.n) { return; }
    let row = i / p.src_offset;
    dst[i] = src[u32(rows[row]) * p.src_offset + i % p.src_offset];
}
