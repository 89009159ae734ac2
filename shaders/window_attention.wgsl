// Fused shifted-window multi-head attention (torchvision's shifted_window_attention between its
// qkv and proj linears). One workgroup handles up to 64 queries of one (image, window, head);
// each thread owns one query and streams the window's keys and values through workgroup memory
// in tiles of 16 with an online (running max) softmax. Padding to whole windows, the cyclic
// shift and the window partition are index arithmetic; padding tokens take the qkv bias (the
// projection of a zero token); the shifted-region mask (-100) comes from region ids.

struct Params {
    batch: u32,
    h: u32,
    w: u32,
    c: u32,
    heads: u32,
    hd: u32,
    wh: u32,
    ww: u32,
    pad_h: u32,
    pad_w: u32,
    shift_h: u32,
    shift_w: u32,
    masked: u32,
    n: u32,
    windows_x: u32,
    windows_y: u32,
    qblocks: u32,
    scale: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> qkv: array<f32>;
@group(0) @binding(1) var<storage, read> qkv_bias: array<f32>;
@group(0) @binding(2) var<storage, read> rel_bias: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
@group(0) @binding(4) var<uniform> p: Params;

const TK: u32 = 16u;
const HD_MAX: u32 = 64u;

var<workgroup> k_tile: array<f32, 1024>; // [TK][HD_MAX]
var<workgroup> v_tile: array<f32, 1024>;

// Shifted-frame coordinates of window token t.
fn shifted(wy: u32, wx: u32, t: u32) -> vec2<u32> {
    return vec2<u32>(wy * p.wh + t / p.ww, wx * p.ww + t % p.ww);
}

// Flat token index in the unpadded frame, or 0xffffffff for a padding token.
fn frame_token(b: u32, s: vec2<u32>) -> u32 {
    let y = (s.x + p.shift_h) % p.pad_h;
    let x = (s.y + p.shift_w) % p.pad_w;
    if (y >= p.h || x >= p.w) { return 0xffffffffu; }
    return (b * p.h + y) * p.w + x;
}

fn axis_class(v: u32, pad: u32, win: u32, shift: u32) -> u32 {
    if (shift == 0u) { return 2u; }
    if (v < pad - win) { return 0u; }
    if (v < pad - shift) { return 1u; }
    return 2u;
}

fn region(s: vec2<u32>) -> u32 {
    return 3u * axis_class(s.x, p.pad_h, p.wh, p.shift_h) + axis_class(s.y, p.pad_w, p.ww, p.shift_w);
}

// Element d of part (0 q, 1 k, 2 v) of head `head` for a token (bias for padding).
fn qkv_value(tok: u32, part: u32, head: u32, d: u32) -> f32 {
    let off = part * p.c + head * p.hd + d;
    if (tok == 0xffffffffu) { return qkv_bias[off]; }
    return qkv[tok * 3u * p.c + off];
}

@compute @workgroup_size(64)
fn window_attention(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var wg = linear_workgroup(wid, nwg);
    let total = p.batch * p.windows_y * p.windows_x * p.heads * p.qblocks;
    if (wg >= total) { return; }
    let qb = wg % p.qblocks;
    wg = wg / p.qblocks;
    let head = wg % p.heads;
    wg = wg / p.heads;
    let wx = wg % p.windows_x;
    wg = wg / p.windows_x;
    let wy = wg % p.windows_y;
    let b = wg / p.windows_y;

    let i = qb * 64u + lid;
    var q_tok = 0xffffffffu;
    var q_region = 0u;
    if (i < p.n) {
        let s = shifted(wy, wx, i);
        q_tok = frame_token(b, s);
        q_region = region(s);
    }
    let has_query = q_tok != 0xffffffffu;
    var q: array<f32, 64>;
    var o: array<f32, 64>;
    for (var d = 0u; d < p.hd; d++) {
        o[d] = 0.0;
        q[d] = 0.0;
        if (has_query) { q[d] = qkv_value(q_tok, 0u, head, d) * p.scale; }
    }
    var m = -3.4028235e38;
    var l = 0.0;

    for (var j0 = 0u; j0 < p.n; j0 += TK) {
        for (var e = lid; e < TK * p.hd; e += 64u) {
            let kk = e / p.hd;
            let d = e % p.hd;
            let j = j0 + kk;
            var kv = 0.0;
            var vv = 0.0;
            if (j < p.n) {
                let tok = frame_token(b, shifted(wy, wx, j));
                kv = qkv_value(tok, 1u, head, d);
                vv = qkv_value(tok, 2u, head, d);
            }
            k_tile[kk * HD_MAX + d] = kv;
            v_tile[kk * HD_MAX + d] = vv;
        }
        workgroupBarrier();
        if (has_query) {
            let count = min(TK, p.n - j0);
            for (var kk = 0u; kk < count; kk++) {
                let j = j0 + kk;
                var s = 0.0;
                for (var d = 0u; d < p.hd; d++) { s = fma(q[d], k_tile[kk * HD_MAX + d], s); }
                s += rel_bias[(head * p.n + i) * p.n + j];
                if (p.masked == 1u && region(shifted(wy, wx, j)) != q_region) { s += -100.0; }
                let m_new = max(m, s);
                let corr = exp(m - m_new);
                let e_s = exp(s - m_new);
                l = l * corr + e_s;
                for (var d = 0u; d < p.hd; d++) { o[d] = fma(e_s, v_tile[kk * HD_MAX + d], o[d] * corr); }
                m = m_new;
            }
        }
        workgroupBarrier();
    }
    if (has_query) {
        let inv = 1.0 / l;
        for (var d = 0u; d < p.hd; d++) { out[q_tok * p.c + head * p.hd + d] = o[d] * inv; }
    }
}
