//! Grasp decoding against the published GR-ConvNet pipeline run in Python
//! (`tools/fixtures/make_grasp_fixtures.py`: skimage gaussian + peak_local_max): the same peaks, and the
//! same smoothed quality, angle and width to 1e-5; the network input normalisations against the
//! reference functions; the grasp rectangle against a hand computation.

use serde_json::Value;
use ssgd::backend::cpu::mask_d::{grconvnet_input, mask_d_input};
use ssgd::core::sampling::{crop_side, Crop};
use ssgd::grasp::decode::{decode, peak_local_max, DecodeParams, Map};
use ssgd::grasp::ImageGrasp;
use ssgd::weights::Weights;

fn fixture() -> Weights {
    Weights::open(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/postprocess.safetensors")).unwrap()
}

fn map(w: &Weights, name: &str) -> Map {
    let t = w.get(name).unwrap();
    let s = t.shape();
    Map { h: s[s.len() - 2], w: s[s.len() - 1], data: t.data().to_vec() }
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn decoding_equals_published_pipeline() {
    let w = fixture();
    let cases: Vec<Value> = serde_json::from_str(w.meta("ssgd.cases").unwrap()).unwrap();
    assert_eq!(cases.len(), 3);
    let p = DecodeParams::default();
    for c in &cases {
        let n = c["name"].as_str().unwrap();
        let d = decode(
            &map(&w, &format!("{n}.pos")),
            &map(&w, &format!("{n}.cos")),
            &map(&w, &format!("{n}.sin")),
            &map(&w, &format!("{n}.width")),
            &p,
        );
        let (eq, ea, ew) = (
            max_diff(&d.q.data, &map(&w, &format!("{n}.q")).data),
            max_diff(&d.angle.data, &map(&w, &format!("{n}.angle")).data),
            max_diff(&d.width.data, &map(&w, &format!("{n}.width_px")).data),
        );
        println!("{n}: max |diff| quality {eq:.2e}, angle {ea:.2e} rad, width {ew:.2e} px");
        assert!(eq <= 1e-5 && ea <= 1e-5 && ew <= 1e-5 * 150.0, "{n}: smoothed maps differ ({eq}, {ea}, {ew})");
        let peaks = peak_local_max(&d.q, p.min_distance, p.threshold_abs, 10);
        let expect: Vec<(usize, usize)> = c["peaks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|rc| (rc[0].as_u64().unwrap() as usize, rc[1].as_u64().unwrap() as usize))
            .collect();
        assert!(!expect.is_empty(), "{n}: fixture has peaks");
        assert_eq!(peaks, expect, "{n}: peaks");
        for (i, &(r, col)) in peaks.iter().enumerate() {
            let ang = c["peak_angle"][i].as_f64().unwrap() as f32;
            let wid = c["peak_width"][i].as_f64().unwrap() as f32;
            assert!((d.angle.at(r, col) - ang).abs() <= 1e-5, "{n} peak {i}: angle {} vs {ang}", d.angle.at(r, col));
            assert!(
                (d.width.at(r, col) - wid).abs() / wid.max(1.0) <= 1e-5,
                "{n} peak {i}: width {} vs {wid}",
                d.width.at(r, col)
            );
        }
    }
}

#[test]
fn input_normalisation_equals_reference() {
    let w = fixture();
    let rgb = w.get("pre.rgb").unwrap();
    let (h, wd) = (rgb.shape()[0], rgb.shape()[1]);
    let depth = w.get("pre.depth").unwrap();
    let mask: Vec<bool> = w.get("pre.mask").unwrap().data().iter().map(|&v| v > 0.5).collect();
    let g = grconvnet_input(rgb.data(), depth.data(), h, wd);
    let e = max_diff(g.data(), w.get("pre.grconvnet").unwrap().data());
    assert!(e <= 1e-6, "GR-ConvNet input differs by {e}");
    let m = mask_d_input(rgb.data(), depth.data(), &mask, h, wd);
    let e = max_diff(m.data(), w.get("pre.mask_d").unwrap().data());
    assert!(e <= 1e-6, "Mask-D input differs by {e}");
}

#[test]
fn rectangle_and_closing_width_by_hand() {
    // Centre (x 100, y 50), angle 90 degrees: the opening axis points up the image (-y).
    let g = ImageGrasp::new(50.0, 100.0, std::f32::consts::FRAC_PI_2, 40.0, 0.9, 0.4);
    assert_eq!(g.width_close, 16.0);
    assert_eq!(g.jaw, 20.0);
    let r = g.rectangle();
    let expect = [[90.0, 70.0], [90.0, 30.0], [110.0, 30.0], [110.0, 70.0]];
    for (p, e) in r.iter().zip(expect) {
        assert!((p[0] - e[0]).abs() < 1e-4 && (p[1] - e[1]).abs() < 1e-4, "{r:?}");
    }
    let l = g.closing_line();
    assert!((l[0][1] - 58.0).abs() < 1e-4 && (l[1][1] - 42.0).abs() < 1e-4, "{l:?}");
}

#[test]
fn crops_clamp_and_scale() {
    let c = Crop::around([10, 10, 19, 19], 640, 480, 224, 224);
    assert_eq!((c.x0, c.y0, c.scale), (0.0, 0.0, 1.0), "clamped at the top-left corner");
    let c = Crop::around([300, 200, 339, 259], 640, 480, 224, 224);
    assert_eq!((c.x0, c.y0), (208.0, 118.0));
    let c = Crop::around([0, 0, 447, 299], 640, 480, 224, 224);
    assert_eq!(c.scale, 2.0, "a 448-pixel object is scaled down by 2");
    assert_eq!(c.to_frame(0.0, 0.0), (c.x0 + 0.5, c.y0 + 0.5));
    let c = Crop::around([300, 200, 339, 259], 1280, 720, 224, 336);
    assert_eq!((c.x0, c.y0, c.scale), (152.0, 62.0, 1.5), "a 336-pixel window centred on the box, seen at 224");
}

#[test]
fn crop_sides_follow_the_focal_length_trained_at() {
    assert_eq!(crop_side(224, None, 924.0), 224, "no declared focal length: the crop's own size");
    for fx in [600.0, 613.0, 630.0] {
        assert_eq!(crop_side(224, Some([600.0, 630.0]), fx), 224, "fx {fx} is in the trained range");
    }
    assert_eq!(crop_side(224, Some([600.0, 630.0]), 945.0), 336, "1.5 x the range's top: 1.5 x the pixels");
    assert_eq!(crop_side(224, Some([600.0, 630.0]), 300.0), 112, "half the range's bottom: half the pixels");
}
