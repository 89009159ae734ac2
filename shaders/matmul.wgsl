// Batched matmul C = act(A @ B + bias) on the GEMM core of gemm_tile.wgsl: A staged as the
// left tile, B as the right one. A is [batch.., M, K] contiguous; B is [.., K, N] or, transposed,
// [.., N, K] (B_TRANS). Batch dimensions (<= 4) broadcast through per-operand matrix strides.
// The switches (activation, bias, B's layout) are override constants: one pipeline per
// combination in use.

struct Params {
    m: u32,
    n: u32,
    k: u32,
    tiles_m: u32,
    tiles_n: u32,
    batch: u32,
    batch_rank: u32,
    _pad0: u32,
    batch_dims: vec4<u32>,
    a_strides: vec4<u32>,
    b_strides: vec4<u32>,
}

@group(0) @binding(0) var<storage, read> a: array<f32>;
@group(0) @binding(1) var<storage, read> b: array<f32>;
@group(0) @binding(2) var<storage, read> bias: array<f32>;
@group(0) @binding(3) var<storage, read_write> c: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

override ACT: u32 = 0u;
override HAS_BIAS: bool = false;
override B_TRANS: bool = false;

@compute @workgroup_size(256)
fn matmul(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let wg = linear_workgroup(wid, nwg);
    let per_batch = p.tiles_m * p.tiles_n;
    if (wg >= per_batch * p.batch) { return; }
    let bi = wg / per_batch;
    let t = wg % per_batch;
    let m0 = (t / p.tiles_n) * TM;
    let n0 = (t % p.tiles_n) * TN;

    var rem = bi;
    var ia = 0u;
    var ib = 0u;
    for (var d = i32(p.batch_rank) - 1; d >= 0; d--) {
        let size = p.batch_dims[d];
        let cd = rem % size;
        rem = rem / size;
        ia += cd * p.a_strides[d];
        ib += cd * p.b_strides[d];
    }
    let a_base = ia * p.m * p.k;
    let b_base = ib * p.k * p.n;

    let tx = lid % 16u;
    let ty = lid / 16u;
    var acc: array<array<f32, 4>, 4>; // zero-initialised

    for (var k0 = 0u; k0 < p.k; k0 += TK) {
        for (var r = 0u; r < 4u; r++) {
            let e = lid + 256u * r;
            // A tile: consecutive threads read consecutive k of one row.
            let row = e / TK;
            let kk = e % TK;
            let gm = m0 + row;
            let gk = k0 + kk;
            var av = 0.0;
            if (gm < p.m && gk < p.k) { av = a[a_base + gm * p.k + gk]; }
            lhs_tile[kk * TM + row] = av;
            // B tile: read along whichever axis is contiguous in memory.
            var bk: u32;
            var bn: u32;
            if (B_TRANS) {
                bn = e / TK;
                bk = e % TK;
            } else {
                bk = e / TN;
                bn = e % TN;
            }
            let gbk = k0 + bk;
            let gbn = n0 + bn;
            var bv = 0.0;
            if (gbk < p.k && gbn < p.n) {
                if (B_TRANS) {
                    bv = b[b_base + gbn * p.k + gbk];
                } else {
                    bv = b[b_base + gbk * p.n + gbn];
                }
            }
            rhs_tile[bk * TN + bn] = bv;
        }
        workgroupBarrier();
        accumulate_tile(&acc, tx, ty);
        workgroupBarrier();
    }

    let c_base = bi * p.m * p.n;
    for (var i = 0u; i < 4u; i++) {
        let gm = m0 + ty + 16u * i;
        if (gm >= p.m) { continue; }
        for (var j = 0u; j < 4u; j++) {
            let gn = n0 + tx + 16u * j;
            if (gn >= p.n) { continue; }
            var v = acc[i][j];
            if (HAS_BIAS) { v += bias[gn]; }
            c[c_base + gm * p.n + gn] = activate(v, ACT);
        }
    }
}
