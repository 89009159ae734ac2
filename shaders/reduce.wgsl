// Tree reductions over the 256 invocations of a workgroup, for the kernels whose entry points are
// `@workgroup_size(256)` (norm, softmax, pool, mask_d). Every invocation passes its partial value
// and receives the workgroup's total; each call ends on a barrier, so calls may follow one another.
// The pairing (lane i with lane i + s, s halving from 128) fixes the order of the additions, so a
// kernel's results do not depend on which reduction it calls first.

var<workgroup> reduce_scratch: array<f32, 256>;

fn workgroup_sum(lid: u32, v: f32) -> f32 {
    reduce_scratch[lid] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s = s >> 1u) {
        if (lid < s) { reduce_scratch[lid] += reduce_scratch[lid + s]; }
        workgroupBarrier();
    }
    let total = reduce_scratch[0];
    workgroupBarrier();
    return total;
}

fn workgroup_max(lid: u32, v: f32) -> f32 {
    reduce_scratch[lid] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s = s >> 1u) {
        if (lid < s) { reduce_scratch[lid] = max(reduce_scratch[lid], reduce_scratch[lid + s]); }
        workgroupBarrier();
    }
    let total = reduce_scratch[0];
    workgroupBarrier();
    return total;
}
