// Prelude prepended to every kernel file: activations, the linear workgroup index of
// dispatches split over two dimensions (at most 65535 workgroups per dimension), bilinear taps.

// erfc(z) for z >= 0 with fractional error below 1.2e-7 everywhere (Numerical Recipes' erfcc),
// so that GELU keeps its relative accuracy in the far negative tail too.
fn erfc_pos(z: f32) -> f32 {
    let t = 1.0 / (1.0 + 0.5 * z);
    let p = -1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (-0.18628806
        + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    return t * exp(-z * z + p);
}

// x * Phi(x) = x/2 * (1 + erf(x / sqrt 2)), PyTorch's exact GELU.
fn gelu(x: f32) -> f32 {
    let c = erfc_pos(abs(x) * 0.7071067811865476);
    if (x >= 0.0) {
        return 0.5 * x * (2.0 - c);
    }
    return 0.5 * x * c;
}

fn activate(x: f32, act: u32) -> f32 {
    switch act {
        case 1u: { return max(x, 0.0); }
        case 2u: { return gelu(x); }
        case 3u: { return 1.0 / (1.0 + exp(-x)); }
        default: { return x; }
    }
}

fn linear_workgroup(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}

// Component i of an 8-slot array packed as two vec4s.
fn slot(a: array<vec4<u32>, 2>, i: u32) -> u32 {
    return a[i / 4u][i % 4u];
}

// PyTorch's align_corners=False source taps of output index o: (i0, i1, weight of i1).
fn taps(o: u32, scale: f32, size: u32) -> vec3<f32> {
    let src = max((f32(o) + 0.5) * scale - 0.5, 0.0);
    let i0 = min(u32(src), size - 1u);
    var i1 = i0;
    if (i0 < size - 1u) { i1 = i0 + 1u; }
    return vec3<f32>(f32(i0), f32(i1), src - f32(i0));
}
