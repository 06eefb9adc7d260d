//! The few ROS messages `assess` reads, decoded from their two wire formats (SPEC §12.6): ROS 1
//! serialization (little endian, packed, strings without a terminator, a `seq` in every header)
//! and ROS 2 CDR (a 4-byte encapsulation header naming the byte order, each primitive aligned
//! to its size from the end of that header, strings with a terminating NUL). Hand-written:
//! the messages are fixed and small, and no maintained crate decodes both formats without a
//! generator step.

use crate::cloud::{Builder, Cloud};
use crate::trajectory::Pose;
use glamx::{DQuat, DVec3};

/// Which wire format a message is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wire {
    /// ROS 1 (`.bag`).
    Ros1,
    /// ROS 2 CDR (`.mcap` with `cdr` message encoding).
    Cdr,
}

/// A cursor over one message's bytes; every read checks the length first.
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where CDR alignment is counted from (after the encapsulation header).
    origin: usize,
    wire: Wire,
    big: bool,
}

type R<T> = std::result::Result<T, String>;

impl<'a> Reader<'a> {
    /// A reader for one message in `wire` format.
    pub fn new(buf: &'a [u8], wire: Wire) -> R<Reader<'a>> {
        match wire {
            Wire::Ros1 => Ok(Reader { buf, pos: 0, origin: 0, wire, big: false }),
            Wire::Cdr => {
                let head = buf.get(..4).ok_or("shorter than the CDR encapsulation header")?;
                let big = match head[1] {
                    0 | 2 => true,
                    1 | 3 => false,
                    k => return Err(format!("unknown CDR encapsulation kind {k}")),
                };
                Ok(Reader { buf, pos: 4, origin: 4, wire, big })
            }
        }
    }

    fn align(&mut self, n: usize) {
        if self.wire == Wire::Cdr {
            let off = (self.pos - self.origin) % n;
            if off != 0 {
                self.pos += n - off;
            }
        }
    }

    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or_else(|| {
            format!("truncated: {n} bytes needed at offset {}, the message has {}", self.pos, self.buf.len())
        })?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn fixed<const N: usize>(&mut self) -> R<[u8; N]> {
        self.align(N);
        let mut b: [u8; N] = self.take(N)?.try_into().expect("N bytes");
        if self.big {
            b.reverse();
        }
        Ok(b)
    }

    fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> R<u32> {
        self.fixed::<4>().map(u32::from_le_bytes)
    }

    fn i32(&mut self) -> R<i32> {
        self.fixed::<4>().map(i32::from_le_bytes)
    }

    fn f64(&mut self) -> R<f64> {
        self.fixed::<8>().map(f64::from_le_bytes)
    }

    fn string(&mut self) -> R<String> {
        let n = self.u32()? as usize;
        let b = self.take(n)?;
        let b = if self.wire == Wire::Cdr { b.strip_suffix(&[0]).unwrap_or(b) } else { b };
        String::from_utf8(b.to_vec()).map_err(|_| "a string that is not UTF-8".to_string())
    }

    /// A sequence's length, checked against the bytes left (each element ≥ `min` bytes).
    fn len(&mut self, min: usize) -> R<usize> {
        let n = self.u32()? as usize;
        let left = self.buf.len() - self.pos.min(self.buf.len());
        if n.saturating_mul(min.max(1)) > left {
            return Err(format!("a sequence of {n} elements in the {left} bytes left"));
        }
        Ok(n)
    }
}

/// `std_msgs/Header`: the stamp in seconds and the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// Seconds since the epoch.
    pub stamp: f64,
    /// The frame the data are in.
    pub frame_id: String,
}

fn header(r: &mut Reader) -> R<Header> {
    if r.wire == Wire::Ros1 {
        r.u32()?; // seq
    }
    let sec = r.i32()? as f64;
    let nsec = r.u32()?;
    if nsec >= 1_000_000_000 {
        return Err(format!("a stamp with {nsec} nanoseconds"));
    }
    Ok(Header { stamp: sec + nsec as f64 * 1e-9, frame_id: r.string()? })
}

fn vec3(r: &mut Reader) -> R<DVec3> {
    Ok(DVec3::new(r.f64()?, r.f64()?, r.f64()?))
}

/// A pose (`geometry_msgs/Pose` or `Transform`): position then orientation x, y, z, w; the
/// quaternion must be of unit length within 1e-3 (SPEC §12.1).
fn pose(r: &mut Reader) -> R<Pose> {
    let t = vec3(r)?;
    let (x, y, z, w) = (r.f64()?, r.f64()?, r.f64()?, r.f64()?);
    let q = DQuat::from_xyzw(x, y, z, w);
    let len = q.length();
    if !t.is_finite() || !(len - 1.0).abs().le(&1e-3) {
        return Err(format!(
            "a pose that is not finite or a quaternion of length {len:.6} (allowed 1 ± 0.001)"
        ));
    }
    Ok(Pose { t, q: q / len })
}

/// `geometry_msgs/PoseStamped`.
pub fn pose_stamped(data: &[u8], wire: Wire) -> R<(Header, Pose)> {
    let mut r = Reader::new(data, wire)?;
    Ok((header(&mut r)?, pose(&mut r)?))
}

/// `nav_msgs/Odometry`: its header and `pose.pose` (the covariance and twist are not read).
pub fn odometry(data: &[u8], wire: Wire) -> R<(Header, Pose)> {
    let mut r = Reader::new(data, wire)?;
    let h = header(&mut r)?;
    r.string()?; // child_frame_id
    Ok((h, pose(&mut r)?))
}

/// One `geometry_msgs/TransformStamped` of a `tf2_msgs/TFMessage`: parent frame (the header's),
/// child frame, stamp and the child's pose in the parent.
#[derive(Clone, Debug, PartialEq)]
pub struct Transform {
    /// The header: stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child: String,
    /// The child frame's pose in the parent frame.
    pub pose: Pose,
}

/// `tf2_msgs/TFMessage` (ROS 1 `tf/tfMessage` has the same layout).
pub fn tf_message(data: &[u8], wire: Wire) -> R<Vec<Transform>> {
    let mut r = Reader::new(data, wire)?;
    let n = r.len(48)?;
    (0..n)
        .map(|_| {
            let header = header(&mut r)?;
            let child = r.string()?;
            Ok(Transform { header, child, pose: pose(&mut r)? })
        })
        .collect()
}

/// `sensor_msgs/PointCloud2` as a scan (SPEC §12.3's rules: an organized cloud, height > 1,
/// keeps no-return entries by index) and its header. `x`, `y`, `z` must be FLOAT32 or FLOAT64
/// fields; other fields are skipped.
pub fn point_cloud2(data: &[u8], wire: Wire) -> R<(Header, Cloud)> {
    let mut r = Reader::new(data, wire)?;
    let h = header(&mut r)?;
    let height = r.u32()? as usize;
    let width = r.u32()? as usize;
    let n_fields = r.len(9)?;
    let mut xyz: [Option<(usize, u8)>; 3] = [None; 3];
    for _ in 0..n_fields {
        let name = r.string()?;
        let offset = r.u32()? as usize;
        let datatype = r.u8()?;
        let _count = r.u32()?;
        if let Some(k) = ["x", "y", "z"].iter().position(|&a| a == name) {
            xyz[k] = Some((offset, datatype));
        }
    }
    let big = r.u8()? != 0;
    let point_step = r.u32()? as usize;
    let row_step = r.u32()? as usize;
    let n_data = r.len(1)?;
    let bytes = r.take(n_data)?;
    let [Some(x), Some(y), Some(z)] = xyz else {
        return Err("a PointCloud2 without x, y and z fields".into());
    };
    let size = |d: u8| match d {
        7 => Ok(4),
        8 => Ok(8),
        _ => Err(format!("x, y, z of datatype {d}: expected FLOAT32 (7) or FLOAT64 (8)")),
    };
    for (off, d) in [x, y, z] {
        if off + size(d)? > point_step {
            return Err(format!("a field at offset {off} beyond the point step {point_step}"));
        }
    }
    if width.checked_mul(point_step).is_none_or(|w| w > row_step)
        || height.checked_mul(row_step) != Some(n_data)
    {
        return Err(format!(
            "{height} × {width} points of {point_step} bytes in rows of {row_step} do not fill its {n_data} data bytes"
        ));
    }
    let read = |p: &[u8], (off, d): (usize, u8)| -> f64 {
        let b = &p[off..off + if d == 7 { 4 } else { 8 }];
        match (d, big) {
            (7, false) => f32::from_le_bytes(b.try_into().unwrap()) as f64,
            (7, true) => f32::from_be_bytes(b.try_into().unwrap()) as f64,
            (_, false) => f64::from_le_bytes(b.try_into().unwrap()),
            (_, true) => f64::from_be_bytes(b.try_into().unwrap()),
        }
    };
    let mut cloud = Builder::new((height > 1).then_some((width, height)));
    for row in 0..height {
        for col in 0..width {
            let p = &bytes[row * row_step + col * point_step..][..point_step];
            cloud.push([read(p, x), read(p, y), read(p, z)]);
        }
    }
    let mut cloud = cloud.finish();
    cloud.stamp = Some(h.stamp);
    Ok((h, cloud))
}

pub mod encode {
    //! Writers of the same messages in both wire formats, for fixtures and tests (what rosbags
    //! or rclpy put on the wire), and a minimal ROS 1 bag writer.
    use super::Wire;

    /// A message being written in `wire` format.
    pub struct Writer {
        /// The bytes so far.
        pub buf: Vec<u8>,
        wire: Wire,
    }

    #[allow(missing_docs)]
    impl Writer {
        /// An empty message (for CDR, its encapsulation header: little endian).
        pub fn new(wire: Wire) -> Writer {
            Writer { buf: if wire == Wire::Cdr { vec![0, 1, 0, 0] } else { Vec::new() }, wire }
        }
        fn align(&mut self, n: usize) {
            if self.wire == Wire::Cdr {
                while !(self.buf.len() - 4).is_multiple_of(n) {
                    self.buf.push(0);
                }
            }
        }
        pub fn u8(&mut self, v: u8) {
            self.buf.push(v);
        }
        pub fn u32(&mut self, v: u32) {
            self.align(4);
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        pub fn f64(&mut self, v: f64) {
            self.align(8);
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        pub fn string(&mut self, s: &str) {
            let nul = self.wire == Wire::Cdr;
            self.u32((s.len() + nul as usize) as u32);
            self.buf.extend_from_slice(s.as_bytes());
            if nul {
                self.buf.push(0);
            }
        }
        pub fn header(&mut self, stamp: f64, frame: &str) {
            if self.wire == Wire::Ros1 {
                self.u32(0);
            }
            self.u32(stamp.floor() as u32);
            self.u32(((stamp - stamp.floor()) * 1e9).round() as u32);
            self.string(frame);
        }
        pub fn pose(&mut self, t: [f64; 3], q: [f64; 4]) {
            for v in t.into_iter().chain(q) {
                self.f64(v);
            }
        }
    }

    /// A ROS 1 bag (format 2.0) of uncompressed chunks, one per message: `messages` are
    /// (topic, type, time in ns, serialized bytes). The index section is left out: readers that
    /// stream the chunks (as `assess`) do not need it.
    pub fn ros1_bag(messages: &[(&str, &str, u64, Vec<u8>)]) -> Vec<u8> {
        fn record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
            let mut h = Vec::new();
            for (k, v) in fields {
                h.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
                h.extend_from_slice(k.as_bytes());
                h.push(b'=');
                h.extend_from_slice(v);
            }
            out.extend_from_slice(&(h.len() as u32).to_le_bytes());
            out.extend_from_slice(&h);
            out.extend_from_slice(&(data.len() as u32).to_le_bytes());
            out.extend_from_slice(data);
        }
        let mut topics: Vec<(&str, &str)> = Vec::new();
        let mut chunks = Vec::new();
        for (topic, kind, time, data) in messages {
            let id = match topics.iter().position(|t| t == &(*topic, *kind)) {
                Some(i) => i,
                None => {
                    topics.push((topic, kind));
                    topics.len() - 1
                }
            } as u32;
            let mut inner = Vec::new();
            let mut conn = Vec::new();
            let fields: [(&str, &[u8]); 4] = [
                ("topic", topic.as_bytes()),
                ("type", kind.as_bytes()),
                ("md5sum", &[b'0'; 32]),
                ("message_definition", b""),
            ];
            record(&mut conn, &fields, &[]);
            // A connection record's data is itself a header: take the fields back out.
            let conn_fields = conn[4..conn.len() - 4].to_vec();
            record(
                &mut inner,
                &[("op", &[7]), ("conn", &id.to_le_bytes()), ("topic", topic.as_bytes())],
                &conn_fields,
            );
            let t = [
                ((time / 1_000_000_000) as u32).to_le_bytes(),
                ((time % 1_000_000_000) as u32).to_le_bytes(),
            ]
            .concat();
            record(&mut inner, &[("op", &[2]), ("conn", &id.to_le_bytes()), ("time", &t)], data);
            record(
                &mut chunks,
                &[("op", &[5]), ("compression", b"none"), ("size", &(inner.len() as u32).to_le_bytes())],
                &inner,
            );
        }
        let mut out = b"#ROSBAG V2.0\n".to_vec();
        let mut header = Vec::new();
        let index_pos = (out.len() + 4096 + chunks.len()) as u64;
        record(
            &mut header,
            &[
                ("op", &[3]),
                ("index_pos", &index_pos.to_le_bytes()),
                ("conn_count", &(topics.len() as u32).to_le_bytes()),
                ("chunk_count", &(messages.len() as u32).to_le_bytes()),
            ],
            &[],
        );
        // The bag header record is padded to 4,096 bytes with spaces in its data.
        let pad = 4096 - header.len();
        header.truncate(header.len() - 4);
        header.extend_from_slice(&(pad as u32).to_le_bytes());
        header.extend(std::iter::repeat_n(b' ', pad));
        out.extend_from_slice(&header);
        out.extend_from_slice(&chunks);
        out
    }

    /// A PointCloud2 of `points` (height 1) with float32 x, y, z and an intensity field between.
    pub fn cloud(wire: Wire, stamp: f64, frame: &str, rows: usize, points: &[[f32; 3]]) -> Vec<u8> {
        let mut w = Writer::new(wire);
        w.header(stamp, frame);
        let width = points.len() / rows;
        w.u32(rows as u32);
        w.u32(width as u32);
        w.u32(4);
        for (name, off) in [("x", 0), ("y", 4), ("intensity", 8), ("z", 12)] {
            w.string(name);
            w.u32(off);
            w.u8(7);
            w.u32(1);
        }
        w.u8(0);
        w.u32(16);
        w.u32(16 * width as u32);
        w.u32(16 * points.len() as u32);
        for p in points {
            for v in [p[0], p[1], 7.5, p[2]] {
                w.buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        w.u8(1);
        w.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cloud_and_a_pose_read_back_in_both_wire_formats() {
        for wire in [Wire::Ros1, Wire::Cdr] {
            let pts = [[1.0f32, 2.0, 3.0], [0.0, 0.0, 0.0], [-1.5, 0.25, 4.0], [f32::NAN, 0.0, 0.0]];
            let (h, c) = point_cloud2(&encode::cloud(wire, 12.25, "os_sensor", 2, &pts), wire).unwrap();
            assert_eq!((h.stamp, h.frame_id.as_str()), (12.25, "os_sensor"));
            assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [-1.5, 0.25, 4.0]]);
            assert_eq!(
                c.organized.as_ref().map(|o| (o.width, o.height, o.no_return.clone())),
                Some((2, 2, vec![1, 3]))
            );
            let mut w = encode::Writer::new(wire);
            w.header(3.5, "map");
            w.pose([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]);
            let (h, p) = pose_stamped(&w.buf, wire).unwrap();
            assert_eq!((h.stamp, p.t), (3.5, DVec3::new(1.0, 2.0, 3.0)));
            // Truncated anywhere: an error, never a panic.
            for n in 0..w.buf.len() {
                assert!(pose_stamped(&w.buf[..n], wire).is_err());
            }
        }
    }
}
