//! `ssgd replay`: the cascade on every synchronised frame of a ROS 2 MCAP bag or a ROS 1 bag
//! (`ros1.rs`), writing the messages the node publishes (PoseArray, MarkerArray, GraspArray) to an
//! MCAP file that Foxglove opens (CDR payloads with their `ros2msg` schemas), each at the log time
//! of the message that completed its frame.

use super::frames::{self, Pairer};
use super::msgs::{CameraInfo, Image, TfMessage};
use super::{ros1, ros_err, TopicArgs};
use crate::cli::args::{CascadeArgs, PoseArgs};
use crate::cli::progress;
use crate::core::error::{Error, Result};
use crate::pipeline::DetectorOptions;
use crate::weights::Weights;
use byteorder::{BigEndian, LittleEndian};
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Arguments of `ssgd replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The bag: a ROS 2 MCAP file (`ros2 bag record -s mcap`; CDR messages) or a ROS 1 bag
    /// (`rosbag record`, the RealSense viewer; format 2.0, plain, bz2 or lz4 chunks).
    #[arg(long)]
    pub bag: PathBuf,
    /// The MCAP file to write: the node's outputs, one set per frame.
    #[arg(long)]
    pub out: PathBuf,
    /// Topics and frames, as the node's.
    #[command(flatten)]
    pub topics: TopicArgs,
    /// Pre-grasp standoff, gripper width limit, approach.
    #[command(flatten)]
    pub pose: PoseArgs,
    /// Models, thresholds, the workspace prior and the backend.
    #[command(flatten)]
    pub cascade: CascadeArgs,
}

/// A CDR payload (its 4-byte encapsulation header, then the data) as `T`.
pub fn from_cdr<T: DeserializeOwned>(data: &[u8], topic: &str) -> Result<T> {
    let bad = |what: String| Error::Input(format!("{topic}: {what}"));
    if data.len() < 4 {
        return Err(bad(format!("a message of {} bytes has no CDR header", data.len())));
    }
    let r = match data[1] {
        0 | 2 => cdr_encoding::from_bytes::<T, BigEndian>(&data[4..]),
        1 | 3 => cdr_encoding::from_bytes::<T, LittleEndian>(&data[4..]),
        k => return Err(bad(format!("CDR encapsulation {k} is not plain CDR"))),
    };
    r.map(|(v, _)| v).map_err(|e| bad(format!("not the expected message: {e}")))
}

/// `value` as a CDR payload (little-endian, with its encapsulation header).
pub fn to_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let mut out = vec![0u8, 1, 0, 0];
    out.extend(cdr_encoding::to_vec::<T, LittleEndian>(value).map_err(|e| Error::Input(format!("CDR: {e}")))?);
    Ok(out)
}

/// The line between the definitions of a `ros2msg` schema.
const SEP: &str = "================================================================================\n";
const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const POSE: &str = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n";
const POINT: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const VECTOR3: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";

/// A `ros2msg` schema: the message's own definition, then each dependency's.
fn schema(own: &str, deps: &[&str]) -> String {
    let mut s = own.to_string();
    for d in deps {
        s.push_str(SEP);
        s.push_str(d);
    }
    s
}

/// The three output channels' (topic suffix, schema name, schema text).
fn schemas() -> [(&'static str, &'static str, String); 3] {
    let pose_array =
        schema("std_msgs/Header header\ngeometry_msgs/Pose[] poses\n", &[HEADER, TIME, POSE, POINT, QUATERNION]);
    let marker = "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n\
        geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
        geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n\
        sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n\
        MeshFile mesh_file\nbool mesh_use_embedded_materials\n";
    let marker_array = schema(
        "Marker[] markers\n",
        &[
            &format!("MSG: visualization_msgs/Marker\n{marker}"),
            HEADER,
            TIME,
            POSE,
            POINT,
            QUATERNION,
            VECTOR3,
            "MSG: std_msgs/ColorRGBA\nfloat32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
            "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n",
            "MSG: sensor_msgs/CompressedImage\nstd_msgs/Header header\nstring format\nuint8[] data\n",
            "MSG: visualization_msgs/UVCoordinate\nfloat32 u\nfloat32 v\n",
            "MSG: visualization_msgs/MeshFile\nstring filename\nuint8[] data\n",
        ],
    );
    let strip = |t: &str| {
        t.lines()
            .filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
            .map(|l| format!("{l}\n"))
            .collect::<String>()
    };
    let grasp = strip(include_str!("../../../ros2/ssgd_msgs/msg/Grasp.msg"));
    let grasp_array = schema(
        &strip(include_str!("../../../ros2/ssgd_msgs/msg/GraspArray.msg")),
        &[
            &format!("MSG: ssgd_msgs/Grasp\n{grasp}"),
            HEADER,
            TIME,
            "MSG: geometry_msgs/PoseStamped\nstd_msgs/Header header\nPose pose\n",
            POSE,
            POINT,
            QUATERNION,
            VECTOR3,
            "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
        ],
    );
    [
        ("grasp_poses", "geometry_msgs/msg/PoseArray", pose_array),
        ("markers", "visualization_msgs/msg/MarkerArray", marker_array),
        ("grasps", "ssgd_msgs/msg/GraspArray", grasp_array),
    ]
}

/// How a bag's messages are serialised.
#[derive(Clone, Copy)]
enum Encoding {
    /// ROS 2: CDR with its encapsulation header.
    Cdr,
    /// ROS 1: little-endian, unaligned.
    Ros1,
}

/// A bag opened for replay.
enum Bag {
    /// A ROS 2 MCAP file, held whole.
    Mcap(Vec<u8>),
    /// A ROS 1 bag, mapped.
    Ros1(ros1::Ros1Bag),
}

impl Bag {
    /// Opens `path` by its first bytes: MCAP or ROS 1 bag 2.0, anything else an error.
    fn open(path: &Path) -> Result<Self> {
        let mut head = vec![0u8; 4096];
        let n = std::fs::File::open(path).and_then(|mut f| f.read(&mut head)).map_err(|e| Error::io(path, e))?;
        head.truncate(n);
        if head.starts_with(ros1::MAGIC) {
            return Ok(Bag::Ros1(ros1::Ros1Bag::open(path, &head)?));
        }
        if !head.starts_with(b"\x89MCAP0\r\n") {
            return Err(Error::Input(format!("{}: neither an MCAP file nor a ROS 1 bag", path.display())));
        }
        Ok(Bag::Mcap(std::fs::read(path).map_err(|e| Error::io(path, e))?))
    }

    /// The number of messages, for the progress bar.
    fn count(&self, path: &Path) -> Result<usize> {
        match self {
            Bag::Mcap(data) => Ok(mcap::MessageStream::new(data).map_err(|e| mcap_err(path, e))?.count()),
            Bag::Ros1(bag) => Ok(bag.count),
        }
    }

    /// Calls `each(topic, log time in ns, payload, encoding)` with every message in order.
    fn for_each(&self, path: &Path, mut each: impl FnMut(&str, u64, &[u8], Encoding) -> Result<()>) -> Result<()> {
        match self {
            Bag::Mcap(data) => {
                for m in mcap::MessageStream::new(data).map_err(|e| mcap_err(path, e))? {
                    let m = m.map_err(|e| mcap_err(path, e))?;
                    each(&m.channel.topic, m.log_time, &m.data, Encoding::Cdr)?;
                }
                Ok(())
            }
            Bag::Ros1(bag) => bag.for_each(path, |m| each(m.topic, m.log_time, m.data, Encoding::Ros1)),
        }
    }
}

fn mcap_err(path: &Path, e: mcap::McapError) -> Error {
    Error::Input(format!("{}: {e}", path.display()))
}

/// What a message of the bag means for the replay.
enum Input {
    Colour(Image),
    Depth(Image),
    Info(Box<CameraInfo>),
    Transforms(TfMessage),
}

/// The message on `topic` decoded, where it is one the replay reads.
fn decode(t: &TopicArgs, topic: &str, data: &[u8], enc: Encoding) -> Result<Option<Input>> {
    let image = |data| match enc {
        Encoding::Cdr => from_cdr::<Image>(data, topic),
        Encoding::Ros1 => ros1::image(data, topic),
    };
    Ok(Some(if topic == t.color_topic {
        Input::Colour(image(data)?)
    } else if topic == t.depth_topic {
        Input::Depth(image(data)?)
    } else if topic == t.info_topic {
        Input::Info(Box::new(match enc {
            Encoding::Cdr => from_cdr(data, topic)?,
            Encoding::Ros1 => ros1::camera_info(data, topic)?,
        }))
    } else if topic == "/tf_static" || topic == "/tf" {
        Input::Transforms(match enc {
            Encoding::Cdr => from_cdr(data, topic)?,
            Encoding::Ros1 => ros1::tf_message(data, topic)?,
        })
    } else {
        return Ok(None);
    }))
}

/// Runs `ssgd replay`.
pub fn run(a: &ReplayArgs) -> Result<()> {
    let bag = Bag::open(&a.bag)?;
    let total = bag.count(&a.bag)?;
    let t = &a.topics;
    let mut pairer = Pairer::new(t.sync_tolerance, &t.planning_frame);
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .library("ssgd replay")
        .create(std::io::Cursor::new(Vec::new()))
        .map_err(|e| ros_err("MCAP writer", e))?;
    let ns = t.output_namespace.trim_end_matches('/');
    let mut channels = Vec::new();
    for (suffix, name, text) in schemas() {
        let schema = writer.add_schema(name, "ros2msg", text.as_bytes()).map_err(|e| ros_err("MCAP schema", e))?;
        channels.push(
            writer
                .add_channel(schema, &format!("{ns}/{suffix}"), "cdr", &BTreeMap::new())
                .map_err(|e| ros_err("MCAP channel", e))?,
        );
    }
    let pose = a.pose.options();
    let options = |seg: &Weights, grasp: &Weights| {
        Ok(DetectorOptions { pose: pose.clone(), ..a.cascade.options(seg, grasp, 0, 0, None)? })
    };
    let (mut frames_done, mut skipped, mut seen) = (0usize, Vec::new(), 0usize);
    let start = std::time::Instant::now();
    a.cascade.with_detector(options, |det| {
        bag.for_each(&a.bag, |topic, log_time, data, enc| {
            seen += 1;
            let new_frame = match decode(t, topic, data, enc)? {
                Some(Input::Colour(i)) => {
                    pairer.colour(i);
                    true
                }
                Some(Input::Depth(i)) => {
                    pairer.depth(i);
                    true
                }
                Some(Input::Info(i)) => {
                    pairer.info(*i);
                    false
                }
                Some(Input::Transforms(m)) => {
                    pairer.transforms(&m.transforms);
                    false
                }
                None => false,
            };
            if new_frame {
                match pairer.take() {
                    Ok(job) => match frames::process(det, &job, &t.planning_frame, pose.approach_offset_m)? {
                        Ok((p, g, k)) => {
                            let payloads = [to_cdr(&p)?, to_cdr(&k)?, to_cdr(&g)?];
                            for (&channel_id, payload) in channels.iter().zip(&payloads) {
                                let header = mcap::records::MessageHeader {
                                    channel_id,
                                    sequence: frames_done as u32,
                                    log_time,
                                    publish_time: log_time,
                                };
                                writer
                                    .write_to_known_channel(&header, payload)
                                    .map_err(|e| ros_err("MCAP write", e))?;
                            }
                            frames_done += 1;
                        }
                        Err(w) => skipped.push(w),
                    },
                    Err(r) => {
                        if let Some(w) = pairer.warning(&r, &t.info_topic) {
                            skipped.push(w);
                        }
                    }
                }
            }
            progress("replay", seen, total.max(seen));
            Ok(())
        })
    })?;
    writer.finish().map_err(|e| ros_err("MCAP finish", e))?;
    let bytes = writer.into_inner().into_inner();
    crate::io::files::write_atomic(&a.out, &bytes)?;
    let mut kinds: BTreeMap<&str, usize> = BTreeMap::new();
    for w in &skipped {
        *kinds.entry(w.as_str()).or_default() += 1;
    }
    for (w, n) in kinds {
        eprintln!("ssgd replay: warning ({n} times): {w}");
    }
    eprintln!(
        "ssgd replay: {frames_done} frames of {seen} messages in {:.1} s, written to {}",
        start.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
