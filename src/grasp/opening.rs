//! The opening fitted to the object: an opening so wide that its closing width (`λ · w_open`)
//! stays wider than the object between the fingers never squeezes it. The fit measures the
//! object's width along the grasp axis through the grasp centre on its mask, over the pixels
//! within the fingers' reach below the grasp point (not the sides of a tall object that the
//! camera sees below its top), and narrows such an opening so that the closing width is at most
//! [`CLOSE_FRACTION_OF_WIDTH`] of it.

use super::ImageGrasp;

/// The closing width a fitted opening gives, as a fraction of the object's measured width: the
/// fingers close 20 % past the width the mask shows, so a mask a little wider than the object
/// still squeezes it.
pub const CLOSE_FRACTION_OF_WIDTH: f32 = 0.8;

/// The least room a fitted opening leaves around a thin object, metres: 5 mm per finger, the
/// clearance the executed grasp labels open with (`tools/scenes/grasp_labels.py --margin`).
pub const MIN_CLEARANCE_M: f64 = 0.010;

/// How far past the grasp point's surface, along the approach (the camera's axis), the
/// fingertips close by default, metres (the clutter benchmark's gripper: 20 mm,
/// `tools/scenes/sim_gripper.py`; `--finger-reach`): the pixels of a mask deeper than this below
/// the grasp centre are parts of the object the fingers do not reach, such as the sides of a tall
/// box that the camera sees beside its top.
pub const FINGER_REACH_M: f64 = 0.02;

/// Mask-free samples a chord bridges (holes in a mask, a handle's gap are not its end), pixels.
const BRIDGE_PX: f32 = 3.0;

/// Sample step along the chord, pixels.
const STEP_PX: f32 = 0.5;

/// A mask's chord through a grasp's centre along its opening axis: how far it reaches each way,
/// pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chord {
    /// Along the axis `(cos θ, -sin θ)`.
    pub ahead: f32,
    /// Against it.
    pub behind: f32,
}

impl Chord {
    /// Its length in pixels: both reaches and one pixel for the centre sample's own extent.
    pub fn length_px(&self) -> f32 {
        self.ahead + self.behind + 1.0
    }
}

/// The mask's chord through the centre of `g` along its opening axis (`(cos θ, -sin θ)` in image
/// coordinates, rows growing downwards), gaps of up to `BRIDGE_PX` (3) bridged; None when the
/// centre is not on the mask. The mask is the pixels of `mask_prob` (`height * width`,
/// row-major) above `thresh` for whose index `within` holds (the pixels within the fingers'
/// reach, [`FINGER_REACH_M`] by default).
pub fn chord(
    mask_prob: &[f32],
    thresh: f32,
    width: usize,
    height: usize,
    g: &ImageGrasp,
    within: impl Fn(usize) -> bool,
) -> Option<Chord> {
    let (x, y, angle) = (g.x, g.y, g.angle);
    let on = |px: f32, py: f32| {
        let (c, r) = (px.round(), py.round());
        if c < 0.0 || r < 0.0 || c as usize >= width || r as usize >= height {
            return false;
        }
        let i = r as usize * width + c as usize;
        mask_prob[i] > thresh && within(i)
    };
    if !on(x, y) {
        return None;
    }
    let (dx, dy) = (angle.cos(), -angle.sin());
    let reach = |sign: f32| {
        let (mut last, mut t) = (0.0f32, STEP_PX);
        while t - last <= BRIDGE_PX && t <= (width + height) as f32 {
            if on(x + sign * t * dx, y + sign * t * dy) {
                last = t;
            }
            t += STEP_PX;
        }
        last
    };
    Some(Chord { ahead: reach(1.0), behind: reach(-1.0) })
}

/// `g` with its opening narrowed, where needed, so that its closing width (`lambda` of the
/// opening) is at most [`CLOSE_FRACTION_OF_WIDTH`] of the object's width `chord` (pixels), but
/// never below `chord + min_clearance_px` (a thin object keeps room for the fingers); `g` as it
/// is when its opening already fits.
pub fn fit(g: &ImageGrasp, chord: f32, min_clearance_px: f32, lambda: f32) -> ImageGrasp {
    let limit = (CLOSE_FRACTION_OF_WIDTH * chord / lambda).max(chord + min_clearance_px);
    if g.width_open <= limit {
        return g.clone();
    }
    ImageGrasp::new(g.y, g.x, g.angle, limit, g.quality, lambda)
}

/// `g` with its opening narrowed to the gripper's largest, `max_px`, where it is wider and the
/// object's width `chord` (pixels) with `min_clearance_px` fits within that; `g` as it is
/// otherwise (a grasp the gripper cannot open stays, for the caller to drop).
pub fn within_stroke(g: &ImageGrasp, chord: f32, min_clearance_px: f32, max_px: f32, lambda: f32) -> ImageGrasp {
    if g.width_open <= max_px || chord + min_clearance_px > max_px {
        return g.clone();
    }
    ImageGrasp::new(g.y, g.x, g.angle, max_px, g.quality, lambda)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w x h` mask with the columns `c0..c1` of rows `r0..r1` set.
    fn rect(w: usize, h: usize, (c0, c1): (usize, usize), (r0, r1): (usize, usize)) -> Vec<f32> {
        (0..w * h).map(|i| ((c0..c1).contains(&(i % w)) && (r0..r1).contains(&(i / w))) as u8 as f32).collect()
    }

    /// A grasp at column x, row y, opening axis at `angle`.
    fn at(x: f32, y: f32, angle: f32) -> ImageGrasp {
        ImageGrasp::new(y, x, angle, 30.0, 1.0, 0.4)
    }

    /// The chord over a flat object (every pixel within reach).
    fn flat_chord(m: &[f32], w: usize, h: usize, g: &ImageGrasp) -> Option<f32> {
        chord(m, 0.5, w, h, g, |_| true).map(|c| c.length_px())
    }

    #[test]
    fn the_chord_is_the_width_along_the_axis() {
        // A bar 20 columns wide and 40 rows tall.
        let m = rect(100, 80, (40, 60), (20, 60));
        let across = flat_chord(&m, 100, 80, &at(50.0, 40.0, 0.0)).unwrap();
        assert!((across - 20.0).abs() <= 1.0, "across {across}");
        let along = flat_chord(&m, 100, 80, &at(50.0, 40.0, std::f32::consts::FRAC_PI_2)).unwrap();
        assert!((along - 40.0).abs() <= 1.0, "along {along}");
        // At 45 degrees the chord ends on the bar's side: 20 * sqrt(2).
        let diagonal = flat_chord(&m, 100, 80, &at(50.0, 40.0, std::f32::consts::FRAC_PI_4)).unwrap();
        assert!((diagonal - 20.0 * 2f32.sqrt()).abs() <= 1.5, "diagonal {diagonal}");
        assert_eq!(flat_chord(&m, 100, 80, &at(10.0, 10.0, 0.0)), None, "off the mask");
    }

    #[test]
    fn the_chord_ends_are_its_reach_each_way() {
        // Columns 40..60: from column 45 the chord reaches 14 ahead (to 59) and 5 back (to 40).
        let m = rect(100, 80, (40, 60), (20, 60));
        let Chord { ahead, behind } = chord(&m, 0.5, 100, 80, &at(45.0, 40.0, 0.0), |_| true).unwrap();
        assert!((ahead - 14.0).abs() <= 0.5 && (behind - 5.0).abs() <= 0.5, "{ahead} {behind}");
        assert_eq!(flat_chord(&m, 100, 80, &at(45.0, 40.0, 0.0)), Some(ahead + behind + 1.0));
        // At angle π the axis turns round: the reaches swap.
        let turned = chord(&m, 0.5, 100, 80, &at(45.0, 40.0, std::f32::consts::PI), |_| true).unwrap();
        let (a2, b2) = (turned.ahead, turned.behind);
        assert!((a2 - behind).abs() <= 0.5 && (b2 - ahead).abs() <= 0.5, "{a2} {b2}");
    }

    #[test]
    fn small_gaps_are_bridged_and_wide_ones_end_the_chord() {
        let mut m = rect(100, 10, (20, 80), (0, 10));
        for c in 49..51 {
            m[5 * 100 + c] = 0.0; // a 2-pixel hole
        }
        assert!((flat_chord(&m, 100, 10, &at(30.0, 5.0, 0.0)).unwrap() - 60.0).abs() <= 1.0);
        for c in 45..55 {
            m[5 * 100 + c] = 0.0; // a 10-pixel gap: two parts
        }
        assert!((flat_chord(&m, 100, 10, &at(30.0, 5.0, 0.0)).unwrap() - 25.0).abs() <= 1.0);
    }

    #[test]
    fn the_sides_below_the_fingers_reach_are_not_the_width() {
        // A box 60 mm tall seen off-axis: its top (columns 40..60, 0.60 m away) and one side the
        // camera sees beside it (columns 60..75, 4 mm deeper a column), one mask.
        let (w, h) = (100, 20);
        let m = rect(w, h, (40, 75), (0, h));
        let depth = |i: usize| match i % w {
            c if c < 60 => 0.60,
            c => 0.60 + 0.004 * (c - 59) as f32,
        };
        let g = at(50.0, 10.0, 0.0);
        let chord = chord(&m, 0.5, w, h, &g, |i| depth(i) <= 0.60 + FINGER_REACH_M as f32 + 1e-6).unwrap().length_px();
        // The top and the 20 mm of side within reach (5 columns): 25, not the mask's 35.
        assert!((chord - 25.0).abs() <= 1.0, "chord {chord}");
    }

    #[test]
    fn only_an_opening_too_wide_to_squeeze_is_narrowed() {
        let g = ImageGrasp::new(40.0, 50.0, 0.3, 65.0, 0.9, 0.4);
        // Width 27: closing 0.4 x 65 = 26 would not squeeze it; narrowed to 0.8 x 27 / 0.4 = 54.
        let f = fit(&g, 27.0, 10.0, 0.4);
        assert!((f.width_open - 54.0).abs() < 1e-4 && (f.width_close - 0.4 * 54.0).abs() < 1e-4);
        assert_eq!((f.x, f.y, f.angle, f.quality, f.jaw), (g.x, g.y, g.angle, g.quality, 27.0));
        // Width 60: 65 fits (closing 26).
        assert_eq!(fit(&g, 60.0, 10.0, 0.4), g);
        // Width 5: 2 x 5 = 10 leaves no room for the fingers; chord + clearance, 15, stands.
        assert!((fit(&g, 5.0, 10.0, 0.4).width_open - 15.0).abs() < 1e-4);
    }

    #[test]
    fn an_opening_past_the_stroke_is_narrowed_only_when_the_object_fits() {
        let g = ImageGrasp::new(40.0, 50.0, 0.3, 100.0, 0.9, 0.4);
        // Stroke 85: an object 70 wide with 10 of clearance fits; the opening becomes 85.
        let n = within_stroke(&g, 70.0, 10.0, 85.0, 0.4);
        assert!((n.width_open - 85.0).abs() < 1e-4 && (n.width_close - 34.0).abs() < 1e-4);
        assert_eq!((n.x, n.y, n.angle, n.quality), (g.x, g.y, g.angle, g.quality));
        // 80 + 10 does not: left as it is (for the caller to drop).
        assert_eq!(within_stroke(&g, 80.0, 10.0, 85.0, 0.4), g);
        // Already within the stroke: untouched.
        assert_eq!(within_stroke(&g, 70.0, 10.0, 120.0, 0.4), g);
    }
}
