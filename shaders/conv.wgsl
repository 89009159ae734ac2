// 2-D convolution as an implicit GEMM: per (image, group), C[cout_g, OH*OW] = W[cout_g, K] @ X[K, OH*OW]
// with K = cin_g*KH*KW, where the X tile is gathered from the input on the fly (no im2col buffer).
// The GEMM core is gemm_tile.wgsl's (W the left tile, X the right one).
// With TRANSPOSED the same GEMM computes a transposed convolution: the weight is read in
// PyTorch's [Cin, Cout/g, KH, KW] layout and X gathers the input pixel whose stride-spaced
// footprint covers the output pixel (zero where none does).
// Epilogue: bias, residual add, activation. The switches are override constants: one pipeline
// per combination in use.

struct Params {
    cin: u32,
    ih: u32,
    iw: u32,
    cout: u32,
    oh: u32,
    ow: u32,
    kh: u32,
    kw: u32,
    stride_h: u32,
    stride_w: u32,
    pad_h: u32,
    pad_w: u32,
    dil_h: u32,
    dil_w: u32,
    groups: u32,
    batch: u32,
    tiles_m: u32,
    tiles_n: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> w: array<f32>;
@group(0) @binding(2) var<storage, read> bias: array<f32>;
@group(0) @binding(3) var<storage, read> residual: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;
@group(0) @binding(5) var<uniform> p: Params;

override ACT: u32 = 0u;
override HAS_BIAS: bool = false;
override HAS_RESIDUAL: bool = false;
override TRANSPOSED: bool = false;

@compute @workgroup_size(256)
fn conv2d(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let wg = linear_workgroup(wid, nwg);
    let per_plane = p.tiles_m * p.tiles_n;
    if (wg >= per_plane * p.batch * p.groups) { return; }
    let plane = wg / per_plane;
    let t = wg % per_plane;
    let img = plane / p.groups;
    let g = plane % p.groups;
    let m0 = (t / p.tiles_n) * TM;
    let n0 = (t % p.tiles_n) * TN;

    let cin_g = p.cin / p.groups;
    let cout_g = p.cout / p.groups;
    let khw = p.kh * p.kw;
    let kdim = cin_g * khw;
    let npix = p.oh * p.ow;
    let x_base = (img * p.cin + g * cin_g) * p.ih * p.iw;
    let w_base = g * cout_g * kdim;

    let tx = lid % 16u;
    let ty = lid / 16u;
    var acc: array<array<f32, 4>, 4>; // zero-initialised

    for (var k0 = 0u; k0 < kdim; k0 += TK) {
        for (var r = 0u; r < 4u; r++) {
            let e = lid + 256u * r;
            let row = e / TK;
            let kk = e % TK;
            let gm = m0 + row;
            let gk = k0 + kk;
            var wv = 0.0;
            if (gm < cout_g && gk < kdim) {
                if (TRANSPOSED) {
                    wv = w[((g * cin_g + gk / khw) * cout_g + gm) * khw + gk % khw];
                } else {
                    wv = w[w_base + gm * kdim + gk];
                }
            }
            lhs_tile[kk * TM + row] = wv;

            let xk = e / TN;
            let xn = e % TN;
            let gxk = k0 + xk;
            let gxn = n0 + xn;
            var xv = 0.0;
            if (gxk < kdim && gxn < npix) {
                let ci = gxk / khw;
                let kr = gxk % khw;
                let ky = kr / p.kw;
                let kx = kr % p.kw;
                let oy = gxn / p.ow;
                let ox = gxn % p.ow;
                var iy: i32;
                var ix: i32;
                if (TRANSPOSED) {
                    let ty = i32(oy + p.pad_h) - i32(ky * p.dil_h);
                    let tx = i32(ox + p.pad_w) - i32(kx * p.dil_w);
                    iy = select(-1, ty / i32(p.stride_h), ty >= 0 && ty % i32(p.stride_h) == 0);
                    ix = select(-1, tx / i32(p.stride_w), tx >= 0 && tx % i32(p.stride_w) == 0);
                } else {
                    iy = i32(oy * p.stride_h + ky * p.dil_h) - i32(p.pad_h);
                    ix = i32(ox * p.stride_w + kx * p.dil_w) - i32(p.pad_w);
                }
                if (iy >= 0 && iy < i32(p.ih) && ix >= 0 && ix < i32(p.iw)) {
                    xv = x[x_base + (ci * p.ih + u32(iy)) * p.iw + u32(ix)];
                }
            }
            rhs_tile[xk * TN + xn] = xv;
        }
        workgroupBarrier();
        accumulate_tile(&acc, tx, ty);
        workgroupBarrier();
    }

    for (var i = 0u; i < 4u; i++) {
        let gm = m0 + ty + 16u * i;
        if (gm >= cout_g) { continue; }
        let co = g * cout_g + gm;
        for (var j = 0u; j < 4u; j++) {
            let gn = n0 + tx + 16u * j;
            if (gn >= npix) { continue; }
            var v = acc[i][j];
            if (HAS_BIAS) { v += bias[co]; }
            let oi = (img * p.cout + co) * npix + gn;
            if (HAS_RESIDUAL) { v += residual[oi]; }
            y[oi] = activate(v, ACT);
        }
    }
}
