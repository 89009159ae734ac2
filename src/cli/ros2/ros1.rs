//! ROS 1 bags (format 2.0, as `rosbag record` and the RealSense viewer write them) for `ssgd
//! replay`: the messages in file order through the `rosbag` crate (plain, bz2 or lz4 chunks), and
//! the ROS 1 serialisation (little-endian, unaligned, `std_msgs/Header` with its `seq`) of
//! `sensor_msgs/Image`, `sensor_msgs/CameraInfo` and `tf2_msgs/TFMessage` read into the ROS 2
//! structs the node uses.

use super::msgs::{
    CameraInfo, Header, Image, Quaternion, RegionOfInterest, TfMessage, Time, Transform, TransformStamped, Vector3,
};
use crate::core::error::{Error, Result};
use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};
use std::collections::HashMap;
use std::path::Path;

/// The first line of every ROS 1 bag of format 2.0.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// One message of a bag: its topic, its record time (ns) and its ROS 1 serialised bytes.
pub struct BagMessage<'a> {
    /// The topic it was recorded on.
    pub topic: &'a str,
    /// The record's time, nanoseconds of the UNIX epoch.
    pub log_time: u64,
    /// The serialised message.
    pub data: &'a [u8],
}

/// The `index_pos` field of the bag header record: where the index section starts (0 in a bag
/// whose recording was cut off before it was indexed).
fn index_pos(data: &[u8]) -> Option<u64> {
    let rest = data.get(MAGIC.len()..)?;
    let len = u32::from_le_bytes(rest.get(..4)?.try_into().ok()?) as usize;
    let mut fields = rest.get(4..4 + len)?;
    while fields.len() >= 4 {
        let n = u32::from_le_bytes(fields[..4].try_into().ok()?) as usize;
        let field = fields.get(4..4 + n)?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            return Some(u64::from_le_bytes(v.try_into().ok()?));
        }
        fields = &fields[4 + n..];
    }
    None
}

/// A ROS 1 bag opened for reading, with its message count (from the index).
pub struct Ros1Bag {
    bag: RosBag,
    /// Messages in the bag, by the index's chunk infos.
    pub count: usize,
}

impl Ros1Bag {
    /// Opens `path`, whose first bytes are `head`; an unindexed or truncated bag is an error that
    /// says how to mend it.
    pub fn open(path: &Path, head: &[u8]) -> Result<Self> {
        let bad = |what: String| Error::Input(format!("{}: {what}", path.display()));
        let len = std::fs::metadata(path).map_err(|e| Error::io(path, e))?.len();
        match index_pos(head) {
            Some(p) if p > MAGIC.len() as u64 && p <= len => {}
            Some(_) => {
                return Err(bad(
                    "a ROS 1 bag without its index (cut off while recording?); run `rosbag reindex` on it first".into(),
                ))
            }
            None => return Err(bad("not a ROS 1 bag of format 2.0 (no bag header record)".into())),
        }
        let bag = RosBag::new(path).map_err(|e| bad(e.to_string()))?;
        let mut count = 0usize;
        for r in bag.index_records() {
            if let IndexRecord::ChunkInfo(info) = r.map_err(|e| bad(e.to_string()))? {
                count += info.entries().map(|e| e.count as usize).sum::<usize>();
            }
        }
        Ok(Self { bag, count })
    }

    /// Calls `each` with every message in file order (the order `rosbag record` wrote them).
    pub fn for_each(&self, path: &Path, mut each: impl FnMut(BagMessage) -> Result<()>) -> Result<()> {
        let bad = |e: rosbag::Error| Error::Input(format!("{}: {e}", path.display()));
        let mut topics: HashMap<u32, String> = HashMap::new();
        for r in self.bag.chunk_records() {
            let ChunkRecord::Chunk(chunk) = r.map_err(bad)? else { continue };
            for m in chunk.messages() {
                match m.map_err(bad)? {
                    MessageRecord::Connection(c) => {
                        topics.insert(c.id, c.topic.to_string());
                    }
                    MessageRecord::MessageData(d) => {
                        let topic = topics.get(&d.conn_id).ok_or_else(|| {
                            Error::Input(format!(
                                "{}: a message on connection {} before its connection record",
                                path.display(),
                                d.conn_id
                            ))
                        })?;
                        each(BagMessage { topic, log_time: d.time, data: d.data })?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// A reader of the ROS 1 serialisation.
struct Reader<'a> {
    data: &'a [u8],
    topic: &'a str,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.data.len() < n {
            return Err(Error::Input(format!("{}: the message ends early (not the expected type?)", self.topic)));
        }
        let (head, rest) = self.data.split_at(n);
        self.data = rest;
        Ok(head)
    }

    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }

    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }

    fn bytes(&mut self) -> Result<Vec<u8>> {
        let n = self.u32()? as usize;
        Ok(self.take(n)?.to_vec())
    }

    fn string(&mut self) -> Result<String> {
        String::from_utf8(self.bytes()?)
            .map_err(|_| Error::Input(format!("{}: a string that is not UTF-8", self.topic)))
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    fn time(&mut self) -> Result<Time> {
        Ok(Time { sec: self.u32()? as i32, nanosec: self.u32()? })
    }

    /// `std_msgs/Header` of ROS 1: `seq` (dropped), stamp, frame.
    fn header(&mut self) -> Result<Header> {
        self.u32()?;
        Ok(Header { stamp: self.time()?, frame_id: self.string()? })
    }

    fn vector3(&mut self) -> Result<Vector3> {
        let [x, y, z] = self.f64s::<3>()?;
        Ok(Vector3 { x, y, z })
    }

    /// The whole message read: trailing bytes mean another type.
    fn done<T>(self, value: T) -> Result<T> {
        if self.data.is_empty() {
            Ok(value)
        } else {
            Err(Error::Input(format!("{}: {} bytes left over (not the expected type?)", self.topic, self.data.len())))
        }
    }
}

/// `sensor_msgs/Image` from its ROS 1 serialisation.
pub fn image(data: &[u8], topic: &str) -> Result<Image> {
    let mut r = Reader { data, topic };
    let image = Image {
        header: r.header()?,
        height: r.u32()?,
        width: r.u32()?,
        encoding: r.string()?,
        is_bigendian: r.u8()?,
        step: r.u32()?,
        data: r.bytes()?,
    };
    r.done(image)
}

/// `sensor_msgs/CameraInfo` from its ROS 1 serialisation (`D`, `K`, `R`, `P` as ROS 2's lower-case
/// fields).
pub fn camera_info(data: &[u8], topic: &str) -> Result<CameraInfo> {
    let mut r = Reader { data, topic };
    let header = r.header()?;
    let (height, width, distortion_model) = (r.u32()?, r.u32()?, r.string()?);
    let n = r.u32()? as usize;
    let d = (0..n).map(|_| r.f64()).collect::<Result<Vec<_>>>()?;
    let info = CameraInfo {
        header,
        height,
        width,
        distortion_model,
        d,
        k: r.f64s()?,
        r: r.f64s()?,
        p: r.f64s()?,
        binning_x: r.u32()?,
        binning_y: r.u32()?,
        roi: RegionOfInterest {
            x_offset: r.u32()?,
            y_offset: r.u32()?,
            height: r.u32()?,
            width: r.u32()?,
            do_rectify: r.u8()? != 0,
        },
    };
    r.done(info)
}

/// `tf2_msgs/TFMessage` from its ROS 1 serialisation.
pub fn tf_message(data: &[u8], topic: &str) -> Result<TfMessage> {
    let mut r = Reader { data, topic };
    let n = r.u32()? as usize;
    let mut transforms = Vec::with_capacity(n.min(1024));
    for _ in 0..n {
        let header = r.header()?;
        let child_frame_id = r.string()?;
        let translation = r.vector3()?;
        let [x, y, z, w] = r.f64s::<4>()?;
        transforms.push(TransformStamped {
            header,
            child_frame_id,
            transform: Transform { translation, rotation: Quaternion { x, y, z, w } },
        });
    }
    r.done(TfMessage { transforms })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(out: &mut Vec<u8>, s: &str) {
        out.extend((s.len() as u32).to_le_bytes());
        out.extend(s.as_bytes());
    }

    fn header(out: &mut Vec<u8>, seq: u32, sec: u32, nsec: u32, frame: &str) {
        for v in [seq, sec, nsec] {
            out.extend(v.to_le_bytes());
        }
        string(out, frame);
    }

    #[test]
    fn an_image_reads_back_and_a_short_one_is_an_error() {
        let mut m = Vec::new();
        header(&mut m, 7, 12, 34, "cam");
        m.extend(2u32.to_le_bytes());
        m.extend(3u32.to_le_bytes());
        string(&mut m, "mono8");
        m.push(0);
        m.extend(3u32.to_le_bytes());
        m.extend(6u32.to_le_bytes());
        m.extend([1, 2, 3, 4, 5, 6]);
        let i = image(&m, "/c").unwrap();
        assert_eq!((i.header.stamp, i.header.frame_id.as_str()), (Time { sec: 12, nanosec: 34 }, "cam"));
        assert_eq!((i.height, i.width, i.encoding.as_str(), i.step), (2, 3, "mono8", 3));
        assert_eq!(i.data, [1, 2, 3, 4, 5, 6]);
        assert!(image(&m[..m.len() - 1], "/c").unwrap_err().to_string().contains("ends early"));
        m.push(0);
        assert!(image(&m, "/c").unwrap_err().to_string().contains("left over"));
    }

    #[test]
    fn a_transform_reads_back() {
        let mut m = 1u32.to_le_bytes().to_vec();
        header(&mut m, 0, 1, 2, "base_link");
        string(&mut m, "camera");
        for v in [0.1f64, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0] {
            m.extend(v.to_le_bytes());
        }
        let t = tf_message(&m, "/tf").unwrap();
        assert_eq!(t.transforms.len(), 1);
        let t = &t.transforms[0];
        assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("base_link", "camera"));
        assert_eq!((t.transform.translation.y, t.transform.rotation.w), (0.2, 1.0));
    }

    #[test]
    fn the_header_gives_the_index_position() {
        let mut h = MAGIC.to_vec();
        let mut fields = Vec::new();
        for (k, v) in [("op", vec![3u8]), ("index_pos", 4117u64.to_le_bytes().to_vec())] {
            fields.extend(((k.len() + 1 + v.len()) as u32).to_le_bytes());
            fields.extend(k.as_bytes());
            fields.push(b'=');
            fields.extend(v);
        }
        h.extend((fields.len() as u32).to_le_bytes());
        h.extend(fields);
        assert_eq!(index_pos(&h), Some(4117));
        assert_eq!(index_pos(MAGIC), None);
    }
}
