// Transposed 2-D convolution, direct (gather) form: each output pixel sums the input pixels whose
// stride-spaced footprint covers it. Weight [Cin, Cout/g, KH, KW] as in PyTorch.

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
    n: u32,
    act: u32,
    has_bias: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> x: array<f32>;
@group(0) @binding(1) var<storage, read> w: array<f32>;
@group(0) @binding(2) var<storage, read> bias: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

@compute @workgroup_size(256)
fn conv_transpose2d(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    if (i >= p.n) { return; }
    let ox = i % p.ow;
    let oy = (i / p.ow) % p.oh;
    let co = (i / (p.ow * p.oh)) % p.cout;
    let img = i / (p.ow * p.oh * p.cout);
    let cin_g = p.cin / p.groups;
    let cout_g = p.cout / p.groups;
    let g = co / cout_g;
    let co_g = co % cout_g;
    var acc = 0.0;
    for (var cg = 0u; cg < cin_g; cg++) {
        let ci = g * cin_g + cg;
        let x_base = (img * p.cin + ci) * p.ih * p.iw;
        let w_base = (ci * cout_g + co_g) * p.kh * p.kw;
        for (var ky = 0u; ky < p.kh; ky++) {
            let ty = i32(oy + p.pad_h) - i32(ky * p.dil_h);
            if (ty < 0 || ty % i32(p.stride_h) != 0) { continue; }
            let iy = u32(ty) / p.stride_h;
            if (iy >= p.ih) { continue; }
            for (var kx = 0u; kx < p.kw; kx++) {
                let tx = i32(ox + p.pad_w) - i32(kx * p.dil_w);
                if (tx < 0 || tx % i32(p.stride_w) != 0) { continue; }
                let ix = u32(tx) / p.stride_w;
                if (ix >= p.iw) { continue; }
                acc = fma(x[x_base + iy * p.iw + ix], w[w_base + ky * p.kw + kx], acc);
            }
        }
    }
    if (p.has_bias == 1u) { acc += bias[co]; }
    y[i] = activate(acc, p.act);
}
