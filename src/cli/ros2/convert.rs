//! Between ROS 2 messages and ssgd's types: a colour image, an aligned depth image and the
//! camera's info into a frame and its intrinsics (checked: encodings, sizes, depth), and one
//! frame's detections into the messages the node publishes.

use super::msgs::{
    self, CameraInfo, ColorRgba, GraspArray, Header, Image, Marker, MarkerArray, PoseArray, PoseStamped,
};
use crate::camera::Intrinsics;
use crate::core::error::{Error, Result};
use crate::frame::{has_depth, RgbdFrame};
use crate::grasp::pose::Pose;
use crate::pipeline::Detections;

/// The intrinsics in a CameraInfo (its K matrix and size).
pub fn intrinsics(info: &CameraInfo) -> Result<Intrinsics> {
    let k = &info.k;
    let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
    if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite() && cx.is_finite() && cy.is_finite()) {
        return Err(Error::Input(format!("camera_info: K has fx {fx}, fy {fy}: not a camera")));
    }
    if info.width == 0 || info.height == 0 {
        return Err(Error::Input("camera_info: width or height is 0".into()));
    }
    Ok(Intrinsics { fx, fy, cx, cy, width: info.width as usize, height: info.height as usize })
}

/// The rows of an image's pixels, `bytes_per_px` each, checked against its step and data.
fn rows<'a>(img: &'a Image, what: &str, bytes_per_px: usize) -> Result<impl Iterator<Item = &'a [u8]>> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    if step < w * bytes_per_px || img.data.len() < step * h {
        return Err(Error::Input(format!(
            "{what}: {} bytes with step {step} for {w} x {h} {} pixels",
            img.data.len(),
            img.encoding
        )));
    }
    Ok(img.data.chunks(step.max(1)).take(h).map(move |r| &r[..w * bytes_per_px]))
}

/// The frame of a colour image (`rgb8` / `bgr8`) and an aligned depth image (`16UC1` in
/// millimetres, read as the CLI reads a 16-bit PNG, or `32FC1` in metres) seen by the camera of
/// `info`: an error for another encoding, sizes that differ, or a depth with no valid pixel.
pub fn frame(colour: &Image, depth: &Image, info: &CameraInfo) -> Result<RgbdFrame> {
    let (w, h) = (colour.width as usize, colour.height as usize);
    if (depth.width, depth.height) != (colour.width, colour.height) {
        return Err(Error::Input(format!(
            "depth is {} x {}, colour {w} x {h}: subscribe to the depth aligned to colour",
            depth.width, depth.height
        )));
    }
    if (info.width, info.height) != (colour.width, colour.height) {
        return Err(Error::Input(format!(
            "camera_info is for {} x {}, the images are {w} x {h}",
            info.width, info.height
        )));
    }
    let rgb: Vec<u8> = match colour.encoding.as_str() {
        "rgb8" => rows(colour, "colour", 3)?.flatten().copied().collect(),
        "bgr8" => rows(colour, "colour", 3)?.flat_map(|r| r.chunks(3).flat_map(|p| [p[2], p[1], p[0]])).collect(),
        other => return Err(Error::Input(format!("colour encoding {other:?}: expected rgb8 or bgr8"))),
    };
    let big = depth.is_bigendian != 0;
    let metres: Vec<f32> = match depth.encoding.as_str() {
        "16UC1" | "mono16" => rows(depth, "depth", 2)?
            .flat_map(|r| {
                r.chunks(2).map(|b| {
                    (if big { u16::from_be_bytes([b[0], b[1]]) } else { u16::from_le_bytes([b[0], b[1]]) }) as f32
                        * 0.001
                })
            })
            .collect(),
        "32FC1" => rows(depth, "depth", 4)?
            .flat_map(|r| {
                r.chunks(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    if big {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    }
                })
            })
            .collect(),
        other => return Err(Error::Input(format!("depth encoding {other:?}: expected 16UC1 (mm) or 32FC1 (m)"))),
    };
    if !metres.iter().any(|&d| has_depth(d)) {
        return Err(Error::Input("depth has no valid pixel (all zero or NaN)".into()));
    }
    RgbdFrame::new(w, h, rgb, metres)
}

fn point(p: [f64; 3]) -> msgs::Vector3 {
    msgs::Vector3 { x: p[0], y: p[1], z: p[2] }
}

fn pose(p: &Pose) -> msgs::Pose {
    let [x, y, z, w] = p.quaternion_xyzw;
    msgs::Pose { position: point(p.position_m), orientation: msgs::Quaternion { x, y, z, w } }
}

/// The messages of one frame's detections: the poses (`PoseArray`), the grasps (`GraspArray`)
/// and their markers (a box per gripper, the closing width as a line, the rank as text), in the
/// robot frame of the detector (`header.frame_id`), highest first.
pub fn messages(
    d: &Detections,
    header: &Header,
    approach_offset_m: f64,
    latency_ms: f64,
) -> (PoseArray, GraspArray, MarkerArray) {
    let poses = PoseArray { header: header.clone(), poses: d.grasps.iter().map(|g| pose(&g.robot_pose)).collect() };
    let grasps = d
        .grasps
        .iter()
        .map(|g| {
            let z = g.robot_pose.axes().column(2).into_owned();
            let [x1, y1, x2, y2] = g.bbox.map(|v| v.max(0.0) as u32);
            msgs::Grasp {
                grasp_pose: PoseStamped { header: header.clone(), pose: pose(&g.robot_pose) },
                grasp_quality: g.image.quality,
                approach_direction: msgs::Vector3 { x: z.x, y: z.y, z: z.z },
                approach_distance: approach_offset_m,
                width_open: g.width_open_m,
                width_close: g.width_close_m,
                object_id: g.object as i32,
                bbox: msgs::RegionOfInterest {
                    x_offset: x1,
                    y_offset: y1,
                    width: x2.saturating_sub(x1),
                    height: y2.saturating_sub(y1),
                    do_rectify: false,
                },
            }
        })
        .collect();
    let grasps = GraspArray { header: header.clone(), grasps, latency_ms };
    let mut markers = vec![Marker { header: header.clone(), ns: "ssgd".into(), action: 3, ..Default::default() }];
    for (rank, g) in d.grasps.iter().enumerate() {
        let id = rank as i32 * 3;
        let colour =
            ColorRgba { r: if rank == 0 { 0.1 } else { 0.9 }, g: if rank == 0 { 0.9 } else { 0.6 }, b: 0.1, a: 0.8 };
        let base = Marker {
            header: header.clone(),
            ns: "ssgd".into(),
            pose: pose(&g.robot_pose),
            color: colour,
            ..Default::default()
        };
        // The open gripper: a box as wide as the opening, 2 cm deep along the closing axis' normal,
        // 4 cm along the approach, centred 2 cm back from the fingertips.
        let mut gripper =
            Marker { id, r#type: 1, scale: msgs::Vector3 { x: 0.02, y: g.width_open_m, z: 0.04 }, ..base.clone() };
        let back = g.robot_pose.backed_off(0.02);
        gripper.pose.position = point(back);
        let a = g.robot_pose.axes();
        let half = 0.5 * g.width_close_m;
        let ends = [-half, half].map(|s| {
            let p = g.robot_pose.position_m;
            point([p[0] + s * a[(0, 1)], p[1] + s * a[(1, 1)], p[2] + s * a[(2, 1)]])
        });
        let closing = Marker {
            id: id + 1,
            r#type: 4,
            pose: msgs::Pose { orientation: msgs::Quaternion { w: 1.0, ..Default::default() }, ..Default::default() },
            scale: msgs::Vector3 { x: 0.004, ..Default::default() },
            points: ends.to_vec(),
            ..base.clone()
        };
        let mut text = Marker {
            id: id + 2,
            r#type: 9,
            scale: msgs::Vector3 { z: 0.03, ..Default::default() },
            text: (rank + 1).to_string(),
            ..base
        };
        text.pose.position = point(g.robot_pose.backed_off(0.06));
        markers.extend([gripper, closing, text]);
    }
    (poses, grasps, MarkerArray { markers })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, encoding: &str, bytes_per_px: u32, data: Vec<u8>) -> Image {
        Image { width: w, height: h, encoding: encoding.into(), step: w * bytes_per_px, data, ..Default::default() }
    }

    fn info(w: u32, h: u32) -> CameraInfo {
        CameraInfo { width: w, height: h, k: [600.0, 0.0, 1.0, 0.0, 600.0, 0.5, 0.0, 0.0, 1.0], ..Default::default() }
    }

    #[test]
    fn images_become_a_frame_and_bad_ones_clear_errors() {
        let rgb = image(2, 1, "rgb8", 3, vec![1, 2, 3, 4, 5, 6]);
        let bgr = image(2, 1, "bgr8", 3, vec![3, 2, 1, 6, 5, 4]);
        let mm = image(2, 1, "16UC1", 2, [700u16, 0].iter().flat_map(|v| v.to_le_bytes()).collect());
        let m = image(2, 1, "32FC1", 4, [0.7f32, f32::NAN].iter().flat_map(|v| v.to_le_bytes()).collect());
        for colour in [&rgb, &bgr] {
            // Millimetres as the CLI reads a 16-bit PNG (u16 as f32 times 0.001), metres as given.
            for (depth, first) in [(&mm, 700f32 * 0.001), (&m, 0.7f32)] {
                let f = frame(colour, depth, &info(2, 1)).unwrap();
                assert_eq!(f.rgb, vec![1, 2, 3, 4, 5, 6]);
                assert_eq!(f.depth[0], first);
                assert!(!has_depth(f.depth[1]));
            }
        }
        let err = |c: &Image, d: &Image, i: &CameraInfo| frame(c, d, i).unwrap_err().to_string();
        assert!(err(&image(2, 1, "mono8", 1, vec![0; 2]), &mm, &info(2, 1)).contains("colour encoding \"mono8\""));
        assert!(err(&rgb, &image(2, 1, "8UC1", 1, vec![1; 2]), &info(2, 1)).contains("depth encoding"));
        assert!(err(&rgb, &mm, &info(4, 3)).contains("camera_info is for 4 x 3"));
        assert!(err(&rgb, &image(1, 1, "16UC1", 2, vec![1, 0]), &info(2, 1)).contains("aligned to colour"));
        assert!(err(&rgb, &image(2, 1, "16UC1", 2, vec![0; 4]), &info(2, 1)).contains("no valid pixel"));
        assert!(err(&image(2, 1, "rgb8", 3, vec![0; 5]), &mm, &info(2, 1)).contains("5 bytes with step 6"));
        // Padded rows (step past the pixels) are read without the padding.
        let padded = Image { step: 8, data: vec![1, 2, 3, 4, 5, 6, 0, 0], ..rgb.clone() };
        assert_eq!(frame(&padded, &mm, &info(2, 1)).unwrap().rgb, vec![1, 2, 3, 4, 5, 6]);
        let k = intrinsics(&info(2, 1)).unwrap();
        assert_eq!((k.fx, k.cx, k.cy, k.width), (600.0, 1.0, 0.5, 2));
        assert!(intrinsics(&CameraInfo::default()).is_err(), "an all-zero CameraInfo");
    }
}
