//! `ssgd ros2`: the cascade as a ROS 2 node (cargo feature `ros2`), on the pure-Rust ROS 2 client
//! `ros2-client` (RustDDS): no ROS installation is needed to build, test or run it.
//!
//! It subscribes to a colour image, the depth aligned to it and the colour camera's info (the
//! RealSense ROS 2 driver's default topics; best-effort sensor QoS, depth 1) and to `/tf_static`
//! (transient-local) and `/tf`; it publishes, in the planning frame, `NS/grasp_poses`
//! (`geometry_msgs/PoseArray`), `NS/grasps` (`ssgd_msgs/GraspArray`) and `NS/markers`
//! (`visualization_msgs/MarkerArray`). A receiving thread keeps only the latest colour and depth
//! pair waiting: a pair that arrives while the cascade runs replaces the one waiting, so nothing
//! queues. A frame whose camera pose in the planning frame is not known, or whose messages are
//! bad (encoding, sizes, no depth), is a warning on stderr and no output; the node goes on.

pub mod convert;
pub mod frames;
pub mod msgs;
pub mod replay;
pub mod ros1;
pub mod tf;

use super::args::{CascadeArgs, PoseArgs};
use crate::core::error::{Error, Result};
use crate::pipeline::DetectorOptions;
use crate::weights::Weights;
use frames::{Job, Pairer};
use msgs::{CameraInfo, GraspArray, Image, MarkerArray, PoseArray, TfMessage};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

/// How long the node stays up after its last frame of `--frames N`.
const LINGER: Duration = Duration::from_secs(2);

/// The topics and frames of the node and the bag replay.
#[derive(clap::Args)]
pub struct TopicArgs {
    /// Colour image topic (sensor_msgs/Image, rgb8 or bgr8).
    #[arg(long, default_value = "/camera/camera/color/image_raw")]
    pub color_topic: String,
    /// Depth image topic, aligned to the colour image (16UC1 in millimetres or 32FC1 in metres).
    #[arg(long, default_value = "/camera/camera/aligned_depth_to_color/image_raw")]
    pub depth_topic: String,
    /// The colour camera's CameraInfo topic (its K matrix gives the intrinsics).
    #[arg(long, default_value = "/camera/camera/color/camera_info")]
    pub info_topic: String,
    /// The frame the grasps are published in; the camera's pose in it comes from /tf_static and
    /// /tf (the colour image's frame_id to this frame).
    #[arg(long, default_value = "base_link")]
    pub planning_frame: String,
    /// Namespace of the outputs: NS/grasps (ssgd_msgs/GraspArray), NS/grasp_poses
    /// (geometry_msgs/PoseArray), NS/markers (visualization_msgs/MarkerArray).
    #[arg(long, default_value = "/ssgd")]
    pub output_namespace: String,
    /// A colour and a depth image are one frame when their stamps are at most this far apart,
    /// seconds.
    #[arg(long, default_value_t = 0.05)]
    pub sync_tolerance: f64,
}

/// Arguments of `ssgd ros2`.
#[derive(clap::Args)]
pub struct Ros2Args {
    /// Topics and frames.
    #[command(flatten)]
    pub topics: TopicArgs,
    /// The DDS domain; default: ROS_DOMAIN_ID, else 0.
    #[arg(long)]
    pub domain_id: Option<u16>,
    /// Stop after publishing this many frames, and 2 s more for reliable subscribers to get the
    /// last (for tests and timing); default: run until killed.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Pre-grasp standoff, gripper width limit, approach.
    #[command(flatten)]
    pub pose: PoseArgs,
    /// Models, thresholds, the workspace prior (and --workspace-box) and the backend.
    #[command(flatten)]
    pub cascade: CascadeArgs,
}

/// The single-slot mailbox between the receiving thread and the cascade: a new job replaces the
/// waiting one.
#[derive(Default)]
struct Mailbox {
    slot: Mutex<(Option<Job>, usize)>,
    ready: Condvar,
}

impl Mailbox {
    fn post(&self, job: Job) {
        let mut s = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if s.0.replace(job).is_some() {
            s.1 += 1;
        }
        self.ready.notify_one();
    }

    /// The waiting job (and how many were replaced before it was taken), waiting up to `timeout`.
    fn take(&self, timeout: Duration) -> Option<(Job, usize)> {
        let s = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        let (mut s, _) =
            self.ready.wait_timeout_while(s, timeout, |s| s.0.is_none()).unwrap_or_else(|e| e.into_inner());
        let replaced = std::mem::take(&mut s.1);
        s.0.take().map(|j| (j, replaced))
    }
}

/// Warnings on stderr, each the same message at most once per `every`: repeated, not flooding.
#[derive(Default)]
struct Warner {
    last: std::collections::HashMap<String, Instant>,
}

impl Warner {
    fn warn(&mut self, every: Duration, msg: String) {
        let now = Instant::now();
        if self.last.get(&msg).is_none_or(|t| now.duration_since(*t) >= every) {
            eprintln!("ssgd ros2: warning: {msg}");
            self.last.insert(msg, now);
        }
    }
}

fn ros_err(what: &str, e: impl std::fmt::Debug) -> Error {
    Error::Input(format!("ros2: {what}: {e:?}"))
}

/// A topic name `/a/b/c` as ros2-client's (namespace, base name).
fn name(full: &str) -> Result<Name> {
    let full = if full.starts_with('/') { full.to_string() } else { format!("/{full}") };
    let (ns, base) = full.rsplit_once('/').unwrap_or(("", &full));
    Name::new(if ns.is_empty() { "/" } else { ns }, base).map_err(|e| Error::Input(format!("topic {full:?}: {e:?}")))
}

/// The domain: `--domain-id`, else `ROS_DOMAIN_ID`, else 0.
fn domain(given: Option<u16>) -> Result<u16> {
    match (given, std::env::var("ROS_DOMAIN_ID")) {
        (Some(d), _) => Ok(d),
        (None, Ok(v)) if !v.trim().is_empty() => {
            v.trim().parse().map_err(|_| Error::Input(format!("ROS_DOMAIN_ID={v:?} is not a domain number")))
        }
        _ => Ok(0),
    }
}

/// Receives the inputs until `stop`, posting each new synchronised frame whose camera pose in
/// the planning frame is known.
fn receive(node: &mut Node, a: &Ros2Args, mailbox: &Mailbox, stop: &std::sync::atomic::AtomicBool) -> Result<()> {
    // Sensor data: best effort, the latest only; /tf_static latched (transient local).
    let sensor = QosProfile::subscription_default();
    let latched = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 100 });
    let tf_qos = QosProfile::publisher_default().history(History::KeepLast { depth: 100 });
    let topic = |n: &mut Node, t: &str, pkg: &str, ty: &str, q| {
        n.create_topic(&name(t)?, MessageTypeName::new(pkg, ty), q).map_err(|e| ros_err(t, e))
    };
    let colour_t = topic(node, &a.topics.color_topic, "sensor_msgs", "Image", &sensor)?;
    let depth_t = topic(node, &a.topics.depth_topic, "sensor_msgs", "Image", &sensor)?;
    let info_t = topic(node, &a.topics.info_topic, "sensor_msgs", "CameraInfo", &sensor)?;
    let tf_static_t = topic(node, "/tf_static", "tf2_msgs", "TFMessage", &latched)?;
    let tf_t = topic(node, "/tf", "tf2_msgs", "TFMessage", &tf_qos)?;
    let sub_err = |e| ros_err("subscription", e);
    let colour = node.create_subscription::<Image>(&colour_t, None).map_err(sub_err)?;
    let depth = node.create_subscription::<Image>(&depth_t, None).map_err(sub_err)?;
    let info = node.create_subscription::<CameraInfo>(&info_t, None).map_err(sub_err)?;
    let tf_static = node.create_subscription::<TfMessage>(&tf_static_t, None).map_err(sub_err)?;
    let tf = node.create_subscription::<TfMessage>(&tf_t, None).map_err(sub_err)?;
    let mut pairer = Pairer::new(a.topics.sync_tolerance, &a.topics.planning_frame);
    let mut warn = Warner::default();
    let every = Duration::from_secs(2);
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let mut heard = false;
        while let Ok(Some((m, _))) = tf_static.take() {
            pairer.transforms(&m.transforms);
            heard = true;
        }
        while let Ok(Some((m, _))) = tf.take() {
            pairer.transforms(&m.transforms);
            heard = true;
        }
        while let Ok(Some((m, _))) = info.take() {
            pairer.info(m);
            heard = true;
        }
        let mut new_frame = false;
        while let Ok(Some((m, _))) = colour.take() {
            pairer.colour(m);
            new_frame = true;
        }
        while let Ok(Some((m, _))) = depth.take() {
            pairer.depth(m);
            new_frame = true;
        }
        if new_frame {
            match pairer.take() {
                Ok(job) => mailbox.post(job),
                Err(r) => {
                    if let Some(w) = pairer.warning(&r, &a.topics.info_topic) {
                        warn.warn(every, w);
                    }
                }
            }
        }
        if !heard && !new_frame {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    Ok(())
}

/// Runs `ssgd ros2`.
pub fn run(a: &Ros2Args) -> Result<()> {
    let domain_id = domain(a.domain_id)?;
    let ctx =
        Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(|e| ros_err("DDS context", e))?;
    let mut node = ctx
        .new_node(NodeName::new("/", "ssgd").map_err(|e| ros_err("node name", e))?, NodeOptions::new())
        .map_err(|e| ros_err("node", e))?;
    let out_qos = QosProfile::publisher_default();
    let ns = a.topics.output_namespace.trim_end_matches('/');
    let out_topic = |t: &str, pkg: &str, ty: &str| {
        node.create_topic(&name(&format!("{ns}/{t}"))?, MessageTypeName::new(pkg, ty), &out_qos)
            .map_err(|e| ros_err(t, e))
    };
    let (poses_t, grasps_t, markers_t) = (
        out_topic("grasp_poses", "geometry_msgs", "PoseArray")?,
        out_topic("grasps", "ssgd_msgs", "GraspArray")?,
        out_topic("markers", "visualization_msgs", "MarkerArray")?,
    );
    let pub_err = |e| ros_err("publisher", e);
    let poses_p = node.create_publisher::<PoseArray>(&poses_t, None).map_err(pub_err)?;
    let grasps_p = node.create_publisher::<GraspArray>(&grasps_t, None).map_err(pub_err)?;
    let markers_p = node.create_publisher::<MarkerArray>(&markers_t, None).map_err(pub_err)?;
    let spinner = node.spinner().map_err(|e| ros_err("spinner", e))?;
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));

    let pose = a.pose.options();
    let options = |seg: &Weights, grasp: &Weights| {
        let opts = a.cascade.options(seg, grasp, 0, 0, None)?;
        Ok(DetectorOptions { pose: pose.clone(), ..opts })
    };
    let mailbox = Mailbox::default();
    let stop = std::sync::atomic::AtomicBool::new(false);
    eprintln!(
        "ssgd ros2: domain {domain_id}, listening on {} + {} + {}, publishing {ns}/grasps, {ns}/grasp_poses, {ns}/markers in {:?}",
        a.topics.color_topic, a.topics.depth_topic, a.topics.info_topic, a.topics.planning_frame
    );
    std::thread::scope(|s| {
        let receiver = s.spawn(|| receive(&mut node, a, &mailbox, &stop));
        let result = a.cascade.with_detector(options, |det| {
            let mut published = 0usize;
            let mut warn = Warner::default();
            while a.frames.is_none_or(|n| published < n) {
                if receiver.is_finished() {
                    return Err(Error::Input("ros2: the receiving thread stopped".into()));
                }
                let Some((job, replaced)) = mailbox.take(Duration::from_millis(200)) else { continue };
                if replaced > 0 {
                    warn.warn(
                        Duration::from_secs(10),
                        format!("frames replaced while the cascade ran (latest-frame-only): {replaced}"),
                    );
                }
                let (p, g, m) = match frames::process(det, &job, &a.topics.planning_frame, pose.approach_offset_m)? {
                    Ok(out) => out,
                    Err(w) => {
                        warn.warn(Duration::from_secs(2), w);
                        continue;
                    }
                };
                let latency_ms = g.latency_ms;
                let n = g.grasps.len();
                poses_p.publish(p).map_err(|e| ros_err("publish", e))?;
                grasps_p.publish(g).map_err(|e| ros_err("publish", e))?;
                markers_p.publish(m).map_err(|e| ros_err("publish", e))?;
                published += 1;
                eprintln!("ssgd ros2: frame {published}: {n} grasps in {latency_ms:.0} ms");
            }
            // ros2-client's publishers cannot wait for their acknowledgements: the participant
            // stays up a while so that reliable subscribers get the last frame (or its resend).
            std::thread::sleep(LINGER);
            Ok(())
        });
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let received =
            receiver.join().unwrap_or_else(|_| Err(Error::Input("ros2: the receiving thread panicked".into())));
        result.and(received)
    })
}
