// The grasp network's per-object inputs, built on the GPU from masks already there: `sample`
// pastes each object's mask at its box (torchvision's paste_masks_in_image, evaluated per pixel),
// or with mask_source 1 reads its [H, W] frame mask, and resamples the RGB-D frame over the
// object's crop; `stats` reduces the crop means; `normalize` applies SS-GD's Mask-D (or
// GR-ConvNet's RGB-D) normalisation in place. out is [K, 5, S, S]: four input channels, then the
// crop mask.

struct Params {
    k: u32,
    h: u32,
    w: u32,
    m: u32,
    s: u32,
    input_layout: u32,
    thresh: f32,
    mask_source: u32,
}

@group(0) @binding(0) var<storage, read> frame: array<f32>;
@group(0) @binding(1) var<storage, read> masks: array<f32>;
@group(0) @binding(2) var<storage, read> boxes: array<f32>;
@group(0) @binding(3) var<storage, read> crops: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;
@group(0) @binding(5) var<storage, read_write> stats: array<f32>;
@group(0) @binding(6) var<uniform> p: Params;

// Bilinear sample of frame plane `c` at (x, y), clamped to the frame.
fn frame_at(c: u32, xf: f32, yf: f32) -> f32 {
    let x = clamp(xf, 0.0, f32(p.w - 1u));
    let y = clamp(yf, 0.0, f32(p.h - 1u));
    let x0 = u32(floor(x));
    let y0 = u32(floor(y));
    let x1 = min(x0 + 1u, p.w - 1u);
    let y1 = min(y0 + 1u, p.h - 1u);
    let fx = x - f32(x0);
    let fy = y - f32(y0);
    let base = c * p.h * p.w;
    return (1.0 - fy) * ((1.0 - fx) * frame[base + y0 * p.w + x0] + fx * frame[base + y0 * p.w + x1])
         + fy * ((1.0 - fx) * frame[base + y1 * p.w + x0] + fx * frame[base + y1 * p.w + x1]);
}

// Value of the padded (M+2)^2 mask of object o at padded position (py, px); 0 on the border.
fn padded_mask(o: u32, py: u32, px: u32) -> f32 {
    if (py == 0u || px == 0u || py > p.m || px > p.m) { return 0.0; }
    return masks[(o * p.m + py - 1u) * p.m + px - 1u];
}

// The pasted mask probability of object o at frame pixel (x, y).
fn pasted(o: u32, x: i32, y: i32) -> f32 {
    let scale = f32(p.m + 2u) / f32(p.m);
    let b0 = boxes[o * 4u];
    let b1 = boxes[o * 4u + 1u];
    let b2 = boxes[o * 4u + 2u];
    let b3 = boxes[o * 4u + 3u];
    let wh = (b2 - b0) * 0.5 * scale;
    let hh = (b3 - b1) * 0.5 * scale;
    let xc = (b2 + b0) * 0.5;
    let yc = (b3 + b1) * 0.5;
    let bx0 = i32(xc - wh);
    let by0 = i32(yc - hh);
    let bx1 = i32(xc + wh);
    let by1 = i32(yc + hh);
    if (x < max(bx0, 0) || x >= min(bx1 + 1, i32(p.w)) || y < max(by0, 0) || y >= min(by1 + 1, i32(p.h))) { return 0.0; }
    let pm = p.m + 2u;
    let bw = u32(max(bx1 - bx0 + 1, 1));
    let bh = u32(max(by1 - by0 + 1, 1));
    let ty = taps(u32(y - by0), f32(pm) / f32(bh), pm);
    let tx = taps(u32(x - bx0), f32(pm) / f32(bw), pm);
    let ya = u32(ty.x);
    let yb = u32(ty.y);
    let xa = u32(tx.x);
    let xb = u32(tx.y);
    return (1.0 - ty.z) * ((1.0 - tx.z) * padded_mask(o, ya, xa) + tx.z * padded_mask(o, ya, xb))
         + ty.z * ((1.0 - tx.z) * padded_mask(o, yb, xa) + tx.z * padded_mask(o, yb, xb));
}

@compute @workgroup_size(256)
fn sample(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    let ss = p.s * p.s;
    if (i >= p.k * ss) { return; }
    let o = i / ss;
    let pix = i % ss;
    let u = pix % p.s;
    let v = pix / p.s;
    let x0 = crops[o * 3u];
    let y0 = crops[o * 3u + 1u];
    let sc = crops[o * 3u + 2u];
    let x = x0 + (f32(u) + 0.5) * sc - 0.5;
    let y = y0 + (f32(v) + 0.5) * sc - 0.5;
    let base = o * 5u * ss + pix;
    for (var c = 0u; c < 4u; c++) { out[base + c * ss] = frame_at(c, x, y); }
    let xi = i32(clamp(floor(x + 0.5), 0.0, f32(p.w - 1u)));
    let yi = i32(clamp(floor(y + 0.5), 0.0, f32(p.h - 1u)));
    var mk = 0.0;
    if (p.mask_source == 1u) {
        mk = masks[(o * p.h + u32(yi)) * p.w + u32(xi)];
    } else {
        mk = pasted(o, xi, yi);
    }
    out[base + 4u * ss] = select(0.0, 1.0, mk > p.thresh);
}

@compute @workgroup_size(256)
fn stats_pass(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let o = linear_workgroup(wid, nwg);
    if (o >= p.k) { return; }
    let ss = p.s * p.s;
    let base = o * 5u * ss;
    var sd = 0.0;
    var sc = 0.0;
    for (var j = lid; j < ss; j += 256u) {
        sd += out[base + 3u * ss + j];
        sc += out[base + j] / 255.0 + out[base + ss + j] / 255.0 + out[base + 2u * ss + j] / 255.0;
    }
    let total_d = workgroup_sum(lid, sd);
    let total_c = workgroup_sum(lid, sc);
    if (lid == 0u) {
        stats[o * 2u] = total_d / f32(ss);
        stats[o * 2u + 1u] = total_c / f32(3u * ss);
    }
}

@compute @workgroup_size(256)
fn normalize(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_workgroup(wid, nwg) * 256u + lid;
    let ss = p.s * p.s;
    if (i >= p.k * ss) { return; }
    let o = i / ss;
    let base = o * 5u * ss + i % ss;
    let dm = stats[o * 2u];
    let cm = stats[o * 2u + 1u];
    let r = out[base] / 255.0 - cm;
    let g = out[base + ss] / 255.0 - cm;
    let bl = out[base + 2u * ss] / 255.0 - cm;
    let d = clamp(out[base + 3u * ss] - dm, -1.0, 1.0);
    if (p.input_layout == 1u) {
        let mk = out[base + 4u * ss];
        out[base] = r * mk;
        out[base + ss] = g * mk;
        out[base + 2u * ss] = bl * mk;
        out[base + 3u * ss] = d;
    } else if (p.input_layout == 2u) {
        out[base] = r;
        out[base + ss] = g;
        out[base + 2u * ss] = bl;
        out[base + 3u * ss] = d;
    } else {
        out[base] = d;
        out[base + ss] = r;
        out[base + 2u * ss] = g;
        out[base + 3u * ss] = bl;
    }
}
