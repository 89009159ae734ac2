//! `ssgd ros2` (cargo feature `ros2`) over loopback DDS, no ROS installation: the node runs as a
//! subprocess on a domain of its own; this test is a second DDS participant that publishes the
//! example frame as rgb8 + 16UC1 + CameraInfo and the camera's pose on /tf_static, and listens to
//! the node's outputs. Bad frames (a mono8 colour image, a CameraInfo of another size, an all-zero
//! depth) must each give a warning and no output, and the node must go on to answer the good
//! frame with one grasp per object, equal to `ssgd detect --extrinsic` on the same frame (poses to
//! 1e-6), in base_link, the pre-grasp back along the approach. `ssgd replay` on an MCAP bag
//! written here with the mcap crate's writer, and on a ROS 1 bag written here byte by byte, must
//! give the same grasps for every frame.
#![cfg(feature = "ros2")]

use serde_json::Value;
use ssgd::cli::ros2::msgs::{
    CameraInfo, GraspArray, Header, Image, PoseArray, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3,
};
use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scene_pile").join(name).to_str().unwrap().to_string()
}

/// The camera's pose in base_link: 0.7 m above it, looking down, turned 0.3 rad about the vertical.
const T_XYZ: [f64; 3] = [0.35, -0.05, 0.7];

fn t_quaternion() -> [f64; 4] {
    // Pi about x (looking down), then 0.3 rad about the robot's z.
    let q = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.3)
        * nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), std::f64::consts::PI);
    [q.i, q.j, q.k, q.w]
}

fn images(stamp: Time) -> (Image, Image, CameraInfo) {
    let rgb = image::open(example("rgb.png")).unwrap().to_rgb8();
    let depth = image::open(example("depth.png")).unwrap().to_luma16();
    let (w, h) = rgb.dimensions();
    let header = Header { stamp, frame_id: "camera_color_optical_frame".into() };
    let colour = Image {
        header: header.clone(),
        height: h,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 3 * w,
        data: rgb.into_raw(),
    };
    let depth = Image {
        header: header.clone(),
        height: h,
        width: w,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: 2 * w,
        data: depth.into_raw().iter().flat_map(|v| v.to_le_bytes()).collect(),
    };
    let c: Value = serde_json::from_str(&std::fs::read_to_string(example("camera.json")).unwrap()).unwrap();
    let f = |k: &str| c[k].as_f64().unwrap();
    let info = CameraInfo {
        header,
        height: h,
        width: w,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [f("fx"), 0.0, f("cx"), 0.0, f("fy"), f("cy"), 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [f("fx"), 0.0, f("cx"), 0.0, 0.0, f("fy"), f("cy"), 0.0, 0.0, 0.0, 1.0, 0.0],
        ..Default::default()
    };
    (colour, depth, info)
}

/// The camera's pose in base_link (`T_XYZ`, `t_quaternion`) as a `/tf_static` message.
fn camera_tf() -> TfMessage {
    let q = t_quaternion();
    TfMessage {
        transforms: vec![TransformStamped {
            header: Header { frame_id: "base_link".into(), ..Default::default() },
            child_frame_id: "camera_color_optical_frame".into(),
            transform: Transform {
                translation: Vector3 { x: T_XYZ[0], y: T_XYZ[1], z: T_XYZ[2] },
                rotation: Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] },
            },
        }],
    }
}

/// Frame `k` of a bag: the example stamped k + 1 s, its depth 10 ms after the colour (within the
/// 50 ms that pairs them).
fn bag_frame(k: usize) -> (Image, Image, CameraInfo) {
    let (c, d, i) = images(Time { sec: k as i32 + 1, nanosec: 0 });
    let d =
        Image { header: Header { stamp: Time { sec: k as i32 + 1, nanosec: 10_000_000 }, ..d.header.clone() }, ..d };
    (c, d, i)
}

/// `ssgd detect` on the example with the same camera pose, as the reference.
fn detect_reference() -> Value {
    let q = t_quaternion();
    let ext = std::env::temp_dir().join(format!("ssgd-ros2-ext-{}.json", std::process::id()));
    std::fs::write(&ext, serde_json::json!({"translation": T_XYZ, "quaternion_xyzw": q}).to_string()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .args(["detect", "--backend", "cpu", "--rgb", &example("rgb.png"), "--depth", &example("depth.png")])
        .args(["--camera", &example("camera.json"), "--extrinsic", ext.to_str().unwrap()])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn the_node_answers_a_frame_as_detect_does_and_survives_bad_ones() {
    session(0);
}

/// The node's time per frame (its GraspArray's latency_ms, frames sent one after another) beside
/// `ssgd bench --stage all` on the same frame: `cargo test --release --features ros2 --test ros2
/// -- --ignored --nocapture`.
#[test]
#[ignore]
fn node_latency_against_detect() {
    let latencies = session(8);
    let mut l = latencies[1..].to_vec();
    l.sort_by(f64::total_cmp);
    let o = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .args(["bench", "--stage", "all", "--backend", "cpu", "--iters", "8", "--warmup", "1"])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    println!("node: frames after the first {l:?} ms, median {:.1} ms", l[l.len() / 2]);
    println!("ssgd bench --stage all:\n{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

/// One run of the node against this test's DDS participant: the bad frames, then the good frame
/// checked against `ssgd detect`, then `extra` more good frames, one after another; the
/// latencies (ms) of the good frames the node reported.
fn session(extra: usize) -> Vec<f64> {
    // Domains up to 232 keep the RTPS ports under 65536.
    let domain = 20 + (std::process::id() % 100) as u16 + if extra > 0 { 100 } else { 0 };
    // With extra frames the node runs until killed: frames sent while it runs replace each other.
    let frames = if extra == 0 { "1" } else { "1000000" };
    let mut child = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .args(["ros2", "--domain-id", &domain.to_string(), "--backend", "cpu", "--frames", frames])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = Arc::new(Mutex::new(Vec::<String>::new()));
    let reader = {
        let (log, err) = (log.clone(), child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                eprintln!("node: {line}");
                log.lock().unwrap().push(line);
            }
        })
    };
    let said = |text: &str| log.lock().unwrap().iter().any(|l| l.contains(text));

    let ctx = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
    let mut node = ctx.new_node(NodeName::new("/", "ssgd_test").unwrap(), NodeOptions::new()).unwrap();
    let spinner = node.spinner().unwrap();
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
    let reliable = QosProfile::publisher_default();
    let latched = reliable.clone().durability(Durability::TransientLocal).history(History::KeepLast { depth: 10 });
    let reliable = reliable.reliability_reliable(WhenFull::DEFAULT);
    let topic = |ns: &str, base: &str, pkg: &str, ty: &str, q: &QosProfile| {
        node.create_topic(&Name::new(ns, base).unwrap(), MessageTypeName::new(pkg, ty), q).unwrap()
    };
    let colour_t = topic("/camera/camera/color", "image_raw", "sensor_msgs", "Image", &reliable);
    let depth_t = topic("/camera/camera/aligned_depth_to_color", "image_raw", "sensor_msgs", "Image", &reliable);
    let info_t = topic("/camera/camera/color", "camera_info", "sensor_msgs", "CameraInfo", &reliable);
    let tf_t = topic("/", "tf_static", "tf2_msgs", "TFMessage", &latched);
    let grasps_t = topic("/ssgd", "grasps", "ssgd_msgs", "GraspArray", &reliable);
    let poses_t = topic("/ssgd", "grasp_poses", "geometry_msgs", "PoseArray", &reliable);
    let colour_p = node.create_publisher::<Image>(&colour_t, None).unwrap();
    let depth_p = node.create_publisher::<Image>(&depth_t, None).unwrap();
    let info_p = node.create_publisher::<CameraInfo>(&info_t, None).unwrap();
    let tf_p = node.create_publisher::<TfMessage>(&tf_t, None).unwrap();
    let grasps_s = node.create_subscription::<GraspArray>(&grasps_t, None).unwrap();
    let poses_s = node.create_subscription::<PoseArray>(&poses_t, None).unwrap();
    let tf = camera_tf();
    tf_p.publish(tf).unwrap();

    // Publishes `frame` every 200 ms until `done` holds (or `limit` passes); true when it held.
    let mut n = 0;
    let mut send_until = |frame: &(Image, Image, CameraInfo), done: &dyn Fn() -> bool, limit: Duration| {
        let start = Instant::now();
        while start.elapsed() < limit {
            n += 1;
            let stamp = Time { sec: n, nanosec: 0 };
            let (mut c, mut d, mut i) = frame.clone();
            (c.header.stamp, d.header.stamp, i.header.stamp) = (stamp, stamp, stamp);
            info_p.publish(i).unwrap();
            colour_p.publish(c).unwrap();
            depth_p.publish(d).unwrap();
            for _ in 0..20 {
                if done() {
                    return true;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        false
    };
    let good = images(Time::default());
    let mono =
        (Image { encoding: "mono8".into(), step: good.0.width, ..good.0.clone() }, good.1.clone(), good.2.clone());
    let other_size = (good.0.clone(), good.1.clone(), CameraInfo { width: 320, height: 240, ..good.2.clone() });
    let zero = (good.0.clone(), Image { data: vec![0; good.1.data.len()], ..good.1.clone() }, good.2.clone());
    let got_output = || matches!(grasps_s.take(), Ok(Some(_)));
    for (frame, warning) in [
        (&mono, "colour encoding \"mono8\": expected rgb8 or bgr8"),
        (&other_size, "camera_info is for 320 x 240"),
        (&zero, "depth has no valid pixel"),
    ] {
        // The node needs a few seconds to load its models and to be discovered.
        assert!(send_until(frame, &|| said(warning), Duration::from_secs(60)), "no warning {warning:?}");
        assert!(!got_output(), "no output for a bad frame ({warning})");
        assert!(child.try_wait().unwrap().is_none(), "the node keeps running after {warning:?}");
    }
    let received: Arc<Mutex<Option<GraspArray>>> = Arc::default();
    let poses: Arc<Mutex<Option<PoseArray>>> = Arc::default();
    let start = Instant::now();
    let arrived = send_until(
        &good,
        &|| {
            if let Ok(Some((m, _))) = grasps_s.take() {
                *received.lock().unwrap() = Some(m);
            }
            if let Ok(Some((m, _))) = poses_s.take() {
                *poses.lock().unwrap() = Some(m);
            }
            received.lock().unwrap().is_some() && poses.lock().unwrap().is_some()
        },
        Duration::from_secs(30),
    );
    assert!(arrived, "no GraspArray and PoseArray for the good frame");
    println!("good frame answered {:.1} s after it was first sent", start.elapsed().as_secs_f64());
    let mut latencies = vec![received.lock().unwrap().as_ref().unwrap().latency_ms];
    for _ in 0..extra {
        let got: Arc<Mutex<Option<f64>>> = Arc::default();
        let once = send_until(
            &good,
            &|| {
                if let Ok(Some((m, _))) = grasps_s.take() {
                    *got.lock().unwrap() = Some(m.latency_ms);
                }
                got.lock().unwrap().is_some()
            },
            Duration::from_secs(30),
        );
        assert!(once, "no answer to a later frame");
        latencies.push(got.lock().unwrap().unwrap());
        // The frames sent while it ran replace one another; let the node drain them.
        std::thread::sleep(Duration::from_millis(2500));
        while let Ok(Some(_)) = grasps_s.take() {}
    }
    let status = child.wait_timeout_or_kill(Duration::from_secs(if extra == 0 { 20 } else { 0 }));
    reader.join().unwrap();
    assert!(extra > 0 || status.is_some_and(|s| s.success()), "the node exits cleanly after --frames 1");

    let g = received.lock().unwrap().take().unwrap();
    let p = poses.lock().unwrap().take().unwrap();
    let reference = detect_reference();
    let want = reference["grasps"].as_array().unwrap();
    assert_eq!(g.header.frame_id, "base_link");
    assert_eq!(p.header.frame_id, "base_link");
    assert_eq!(g.grasps.len(), want.len(), "one grasp per object, as detect");
    assert_eq!(p.poses.len(), want.len());
    assert!(g.latency_ms > 0.0);
    let f = |v: &Value| v.as_f64().unwrap();
    for ((got, pose), w) in g.grasps.iter().zip(&p.poses).zip(want) {
        let r = &w["pose"]["robot"];
        let (pos, q) = (&got.grasp_pose.pose.position, &got.grasp_pose.pose.orientation);
        let wp: Vec<f64> = r["position_m"].as_array().unwrap().iter().map(f).collect();
        let wq: Vec<f64> = r["quaternion_xyzw"].as_array().unwrap().iter().map(f).collect();
        assert!((pos.x - wp[0]).abs() < 1e-6 && (pos.y - wp[1]).abs() < 1e-6 && (pos.z - wp[2]).abs() < 1e-6);
        assert!([q.x, q.y, q.z, q.w].iter().zip(&wq).all(|(a, b)| (a - b).abs() < 1e-6), "{q:?} against {wq:?}");
        assert_eq!(pose, &got.grasp_pose.pose, "the PoseArray holds the same poses");
        assert!(
            (got.width_open - f(&w["width_open_m"])).abs() < 1e-6
                && (got.width_close - f(&w["width_close_m"])).abs() < 1e-6
        );
        // The pre-grasp lies back along the approach direction.
        let d = &got.approach_direction;
        let pre = [
            pos.x - got.approach_distance * d.x,
            pos.y - got.approach_distance * d.y,
            pos.z - got.approach_distance * d.z,
        ];
        let wpre: Vec<f64> = w["pre_grasp"]["robot_xyz_m"].as_array().unwrap().iter().map(f).collect();
        assert!(pre.iter().zip(&wpre).all(|(a, b)| (a - b).abs() < 1e-6), "{pre:?} against {wpre:?}");
        assert_eq!(got.object_id as u64, w["object"].as_u64().unwrap());
    }
    latencies
}

/// Waiting for a child with a deadline.
trait WaitTimeout {
    fn wait_timeout_or_kill(&mut self, limit: Duration) -> Option<std::process::ExitStatus>;
}

impl WaitTimeout for std::process::Child {
    fn wait_timeout_or_kill(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < limit {
            if let Ok(Some(s)) = self.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.kill();
        None
    }
}

/// Writes a bag of `n` frames (the example, stamps a second apart) with the mcap crate's writer:
/// `/tf_static` once, then CameraInfo, colour and depth per frame; each message CDR-encoded.
fn write_bag(path: &Path, n: usize) {
    use ssgd::cli::ros2::replay::to_cdr;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(std::fs::File::create(path).unwrap()))
        .unwrap();
    let meta = std::collections::BTreeMap::new();
    let mut channel = |topic: &str, ty: &str| {
        let schema = w.add_schema(ty, "ros2msg", b"").unwrap();
        w.add_channel(schema, topic, "cdr", &meta).unwrap()
    };
    let tf_c = channel("/tf_static", "tf2_msgs/msg/TFMessage");
    let info_c = channel("/camera/camera/color/camera_info", "sensor_msgs/msg/CameraInfo");
    let colour_c = channel("/camera/camera/color/image_raw", "sensor_msgs/msg/Image");
    let depth_c = channel("/camera/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image");
    let write = |w: &mut mcap::Writer<_>, channel_id: u16, t: u64, data: Vec<u8>| {
        let h = mcap::records::MessageHeader { channel_id, sequence: 0, log_time: t, publish_time: t };
        w.write_to_known_channel(&h, &data).unwrap();
    };
    let tf = camera_tf();
    write(&mut w, tf_c, 1_000, to_cdr(&tf).unwrap());
    for k in 0..n {
        let t = (k as u64 + 1) * 1_000_000_000;
        let (c, d, i) = bag_frame(k);
        write(&mut w, info_c, t, to_cdr(&i).unwrap());
        write(&mut w, colour_c, t + 1_000, to_cdr(&c).unwrap());
        write(&mut w, depth_c, t + 10_000_000, to_cdr(&d).unwrap());
    }
    w.finish().unwrap();
}

/// ROS 1 serialisation: a string (length, then bytes).
fn ros1_string(out: &mut Vec<u8>, s: &str) {
    out.extend((s.len() as u32).to_le_bytes());
    out.extend(s.as_bytes());
}

/// ROS 1 serialisation of `std_msgs/Header` (with its `seq`).
fn ros1_header(out: &mut Vec<u8>, h: &Header) {
    out.extend(0u32.to_le_bytes());
    out.extend((h.stamp.sec as u32).to_le_bytes());
    out.extend(h.stamp.nanosec.to_le_bytes());
    ros1_string(out, &h.frame_id);
}

fn ros1_image(i: &Image) -> Vec<u8> {
    let mut out = Vec::new();
    ros1_header(&mut out, &i.header);
    out.extend(i.height.to_le_bytes());
    out.extend(i.width.to_le_bytes());
    ros1_string(&mut out, &i.encoding);
    out.push(i.is_bigendian);
    out.extend(i.step.to_le_bytes());
    out.extend((i.data.len() as u32).to_le_bytes());
    out.extend(&i.data);
    out
}

fn ros1_camera_info(c: &CameraInfo) -> Vec<u8> {
    let mut out = Vec::new();
    ros1_header(&mut out, &c.header);
    out.extend(c.height.to_le_bytes());
    out.extend(c.width.to_le_bytes());
    ros1_string(&mut out, &c.distortion_model);
    out.extend((c.d.len() as u32).to_le_bytes());
    for v in c.d.iter().chain(&c.k).chain(&c.r).chain(&c.p) {
        out.extend(v.to_le_bytes());
    }
    for v in [c.binning_x, c.binning_y, 0, 0, 0, 0] {
        out.extend(v.to_le_bytes());
    }
    out.push(0);
    out
}

fn ros1_tf(m: &TfMessage) -> Vec<u8> {
    let mut out = (m.transforms.len() as u32).to_le_bytes().to_vec();
    for t in &m.transforms {
        ros1_header(&mut out, &t.header);
        ros1_string(&mut out, &t.child_frame_id);
        let (p, q) = (&t.transform.translation, &t.transform.rotation);
        for v in [p.x, p.y, p.z, q.x, q.y, q.z, q.w] {
            out.extend(v.to_le_bytes());
        }
    }
    out
}

/// A record header's fields (`name=value`, each with its length).
fn ros1_fields(fields: &[(&str, &[u8])]) -> Vec<u8> {
    let mut header = Vec::new();
    for (name, value) in fields {
        header.extend(((name.len() + 1 + value.len()) as u32).to_le_bytes());
        header.extend(name.as_bytes());
        header.push(b'=');
        header.extend(*value);
    }
    header
}

/// A bag record: its header, then its data, each with its length.
fn ros1_record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
    let header = ros1_fields(fields);
    out.extend((header.len() as u32).to_le_bytes());
    out.extend(header);
    out.extend((data.len() as u32).to_le_bytes());
    out.extend(data);
}

/// A ROS 1 time (seconds, nanoseconds) from nanoseconds.
fn ros1_time(ns: u64) -> [u8; 8] {
    let mut t = [0u8; 8];
    t[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    t[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    t
}

/// Writes a ROS 1 bag (format 2.0, as `rosbag record` lays it out: the bag header padded to 4 KiB,
/// one uncompressed chunk per frame with its connection and index records, then the index
/// section's connections and chunk infos) of the same frames and times as `write_bag`.
fn write_ros1_bag(path: &Path, n: usize) {
    const TOPICS: [(&str, &str, &str); 4] = [
        ("/tf_static", "tf2_msgs/TFMessage", "94810edda583a504dfda3829e70d7eec"),
        ("/camera/camera/color/camera_info", "sensor_msgs/CameraInfo", "c9a58c1b0b154e0e6da7578cb991d214"),
        ("/camera/camera/color/image_raw", "sensor_msgs/Image", "060021388200f6f0f447d0fcd9c64743"),
        ("/camera/camera/aligned_depth_to_color/image_raw", "sensor_msgs/Image", "060021388200f6f0f447d0fcd9c64743"),
    ];
    // A connection record: its data is a header of its own (topic, type, md5sum, definition).
    let connection = |out: &mut Vec<u8>, id: u32| {
        let (topic, ty, md5) = TOPICS[id as usize];
        let data = ros1_fields(&[
            ("topic", topic.as_bytes()),
            ("type", ty.as_bytes()),
            ("md5sum", md5.as_bytes()),
            ("message_definition", b""),
        ]);
        ros1_record(out, &[("op", &[7]), ("conn", &id.to_le_bytes()), ("topic", topic.as_bytes())], &data);
    };
    let tf = camera_tf();
    // Per chunk: (messages as (connection, time, bytes)).
    let mut chunks: Vec<Vec<(u32, u64, Vec<u8>)>> = Vec::new();
    for k in 0..n {
        let t = (k as u64 + 1) * 1_000_000_000;
        let (c, d, i) = bag_frame(k);
        let mut chunk = Vec::new();
        if k == 0 {
            chunk.push((0, 1_000, ros1_tf(&tf)));
        }
        chunk.push((1, t, ros1_camera_info(&i)));
        chunk.push((2, t + 1_000, ros1_image(&c)));
        chunk.push((3, t + 10_000_000, ros1_image(&d)));
        chunks.push(chunk);
    }
    let mut body = Vec::new();
    let mut infos = Vec::new();
    let mut seen = [false; 4];
    for chunk in &chunks {
        let chunk_pos = body.len() as u64;
        let mut inner = Vec::new();
        let mut index: Vec<Vec<(u64, u32)>> = vec![Vec::new(); 4];
        for (conn, t, data) in chunk {
            if !seen[*conn as usize] {
                connection(&mut inner, *conn);
                seen[*conn as usize] = true;
            }
            index[*conn as usize].push((*t, inner.len() as u32));
            ros1_record(&mut inner, &[("op", &[2]), ("conn", &conn.to_le_bytes()), ("time", &ros1_time(*t))], data);
        }
        let size = (inner.len() as u32).to_le_bytes();
        ros1_record(&mut body, &[("op", &[5]), ("compression", b"none"), ("size", &size)], &inner);
        let mut counts = Vec::new();
        for (conn, entries) in index.iter().enumerate().filter(|(_, e)| !e.is_empty()) {
            let mut data = Vec::new();
            for (t, offset) in entries {
                data.extend(ros1_time(*t));
                data.extend(offset.to_le_bytes());
            }
            let (c, count) = ((conn as u32).to_le_bytes(), (entries.len() as u32).to_le_bytes());
            ros1_record(
                &mut body,
                &[("op", &[4]), ("ver", &1u32.to_le_bytes()), ("conn", &c), ("count", &count)],
                &data,
            );
            counts.push((conn as u32, entries.len() as u32));
        }
        let (start, end) = (chunk.first().unwrap().1, chunk.last().unwrap().1);
        infos.push((chunk_pos, start, end, counts));
    }
    // The bag header record is padded to 4096 bytes; chunk positions count from the file's start.
    let head_len = 13 + 4096;
    let mut index_section = Vec::new();
    for id in 0..4 {
        connection(&mut index_section, id);
    }
    for (pos, start, end, counts) in &infos {
        let mut data = Vec::new();
        for (c, k) in counts {
            data.extend(c.to_le_bytes());
            data.extend(k.to_le_bytes());
        }
        let (pos, start, end) = ((head_len + pos).to_le_bytes(), ros1_time(*start), ros1_time(*end));
        let count = (counts.len() as u32).to_le_bytes();
        let fields: [(&str, &[u8]); 6] = [
            ("op", &[6]),
            ("ver", &1u32.to_le_bytes()),
            ("chunk_pos", &pos),
            ("start_time", &start),
            ("end_time", &end),
            ("count", &count),
        ];
        ros1_record(&mut index_section, &fields, &data);
    }
    let index_pos = (head_len + body.len() as u64).to_le_bytes();
    let (conns, nchunks) = (4u32.to_le_bytes(), (chunks.len() as u32).to_le_bytes());
    let fields: [(&str, &[u8]); 4] =
        [("op", &[3]), ("index_pos", &index_pos), ("conn_count", &conns), ("chunk_count", &nchunks)];
    let header = ros1_fields(&fields);
    let pad = 4096 - 8 - header.len();
    let header =
        [&(header.len() as u32).to_le_bytes()[..], &header, &(pad as u32).to_le_bytes(), &vec![b' '; pad]].concat();
    let file = [b"#ROSBAG V2.0\n".as_slice(), &header, &body, &index_section].concat();
    std::fs::write(path, file).unwrap();
}

/// Which writer makes the bag a replay test reads.
#[derive(Clone, Copy)]
enum BagKind {
    /// ROS 2 MCAP, by the mcap crate's writer.
    Mcap,
    /// ROS 1 bag 2.0, by `write_ros1_bag` (this file's own writer of the format).
    Ros1,
}

/// Replays a bag of `n` frames; the output's GraspArrays, their log times, and the seconds taken.
fn replay(n: usize, kind: BagKind) -> (Vec<(GraspArray, u64)>, Vec<String>, f64) {
    let dir = std::env::temp_dir().join(format!("ssgd-replay-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (bag, out) = match kind {
        BagKind::Mcap => (dir.join("in.mcap"), dir.join("out.mcap")),
        BagKind::Ros1 => (dir.join("in.bag"), dir.join("out-ros1.mcap")),
    };
    match kind {
        BagKind::Mcap => write_bag(&bag, n),
        BagKind::Ros1 => write_ros1_bag(&bag, n),
    }
    let start = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .args(["replay", "--bag", bag.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "cpu"])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    let secs = start.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    println!("{err}");
    assert!(o.status.success(), "{err}");
    let data = std::fs::read(&out).unwrap();
    let (mut grasps, mut schemas) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        if let Some(s) = &m.channel.schema {
            if !schemas.contains(&s.name) {
                schemas.push(s.name.clone());
            }
        }
        if m.channel.topic == "/ssgd/grasps" {
            grasps
                .push((ssgd::cli::ros2::replay::from_cdr::<GraspArray>(&m.data, "/ssgd/grasps").unwrap(), m.log_time));
        }
    }
    (grasps, schemas, secs)
}

#[test]
fn a_bag_replayed_gives_detects_grasps_for_every_frame() {
    check_replay(replay(3, BagKind::Mcap), 3);
}

#[test]
fn a_ros1_bag_replayed_gives_detects_grasps_for_every_frame() {
    check_replay(replay(2, BagKind::Ros1), 2);
}

/// Every frame's GraspArray equals `ssgd detect`'s grasps (positions to 1e-6), in base_link, at
/// the log time of the depth image that completed the frame, stamped as its colour image.
fn check_replay((grasps, schemas, _): (Vec<(GraspArray, u64)>, Vec<String>, f64), n: usize) {
    assert_eq!(grasps.len(), n, "one GraspArray per frame");
    assert_eq!(
        schemas,
        ["geometry_msgs/msg/PoseArray", "visualization_msgs/msg/MarkerArray", "ssgd_msgs/msg/GraspArray"]
    );
    let want = detect_reference();
    let want = want["grasps"].as_array().unwrap();
    for (k, (g, log_time)) in grasps.iter().enumerate() {
        // At the log time of the message that completed the frame (its depth), stamped as its colour.
        assert_eq!(*log_time, (k as u64 + 1) * 1_000_000_000 + 10_000_000);
        assert_eq!(g.header.stamp, Time { sec: k as i32 + 1, nanosec: 0 });
        assert_eq!(g.header.frame_id, "base_link");
        assert_eq!(g.grasps.len(), want.len());
        for (got, w) in g.grasps.iter().zip(want) {
            let wp: Vec<f64> =
                w["pose"]["robot"]["position_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let p = &got.grasp_pose.pose.position;
            assert!((p.x - wp[0]).abs() < 1e-6 && (p.y - wp[1]).abs() < 1e-6 && (p.z - wp[2]).abs() < 1e-6);
        }
    }
}

/// A 30-frame bag's replay time: `cargo test --release --features ros2 --test ros2 -- --ignored
/// --nocapture replay_of_30_frames`.
#[test]
#[ignore]
fn replay_of_30_frames() {
    let (grasps, _, secs) = replay(30, BagKind::Mcap);
    assert_eq!(grasps.len(), 30);
    println!("30 frames replayed in {secs:.1} s ({:.0} ms a frame)", 1e3 * secs / 30.0);
}

/// A ROS 1 bag whose index was never written (its header's index_pos 0, as a recording cut off
/// leaves it) and a file that is no bag are clear errors, and no output file is written.
#[test]
fn an_unindexed_bag_and_a_non_bag_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("ssgd-replay-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("cut.bag");
    write_ros1_bag(&bag, 1);
    let mut data = std::fs::read(&bag).unwrap();
    let at = data.windows(10).position(|w| w == b"index_pos=").unwrap() + 10;
    data[at..at + 8].fill(0);
    std::fs::write(&bag, data).unwrap();
    let not_bag = dir.join("notes.bag");
    std::fs::write(&not_bag, "not a bag").unwrap();
    for (input, message) in [(&bag, "rosbag reindex"), (&not_bag, "neither an MCAP file nor a ROS 1 bag")] {
        let out = dir.join("out.mcap");
        let o = Command::new(env!("CARGO_BIN_EXE_ssgd"))
            .args(["replay", "--bag", input.to_str().unwrap(), "--out", out.to_str().unwrap(), "--backend", "cpu"])
            .env("XDG_RUNTIME_DIR", std::env::temp_dir())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(message), "{err}");
        assert!(!out.exists(), "no output for a bag that cannot be read");
    }
}
