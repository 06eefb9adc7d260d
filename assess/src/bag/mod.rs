//! ROS bags (SPEC §12.6): ROS 2 MCAP files (the `mcap` crate) and ROS 1 `.bag` files (the
//! `rosbag` crate), read as a stream of messages (MCAP from the file, ROS 1 from the `rosbag`
//! crate's memory map), so a bag larger than memory
//! is read a chunk at a time; [`wire`] decodes the messages `assess` needs.

mod mcap_check;
pub mod tf;
pub mod wire;

use std::collections::BTreeMap;
use std::path::Path;
use sylva_core::error::{Error, Result};
pub use wire::Wire;

/// The index position a ROS 1 bag's header declares, checked to lie inside the file (the
/// `rosbag` crate slices the file at it unchecked).
fn ros1_index_pos(file: &[u8]) -> std::result::Result<u64, String> {
    const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
    let rest = file.strip_prefix(MAGIC).ok_or("not a ROS 1 bag of format 2.0 (no `#ROSBAG V2.0` line)")?;
    let len = rest.get(..4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize);
    let mut header = len.and_then(|n| rest.get(4..4 + n)).ok_or("a truncated bag header")?;
    // The chunks start after the header record's data (its padding).
    let after = 4 + header.len();
    let pad = rest.get(after..after + 4).ok_or("a truncated bag header")?;
    let start =
        (MAGIC.len() + after + 4) as u64 + u32::from_le_bytes(pad.try_into().expect("4 bytes")) as u64;
    while header.len() >= 4 {
        let n = u32::from_le_bytes(header[..4].try_into().expect("4 bytes")) as usize;
        let field = header.get(4..4 + n).ok_or("a truncated bag header")?;
        header = &header[4 + n..];
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            let pos =
                u64::from_le_bytes(v.try_into().map_err(|_| "a bag header whose index_pos is not 8 bytes")?);
            if pos < start || pos > file.len() as u64 {
                return Err(format!(
                    "its index position {pos} lies outside its {} bytes: an unindexed or truncated bag (`rosbag reindex` repairs one)",
                    file.len()
                ));
            }
            return Ok(pos);
        }
    }
    Err("a bag header without index_pos".into())
}

/// A ROS 1 connection: its topic and message type.
type Connection = (String, String);

/// One topic of a bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    /// The topic's name.
    pub name: String,
    /// Its message type, as the bag names it (`sensor_msgs/msg/PointCloud2` or
    /// `sensor_msgs/PointCloud2`).
    pub kind: String,
    /// Messages on it.
    pub count: u64,
}

impl Topic {
    /// The type without its package's `msg/`: `sensor_msgs/PointCloud2` for both ROS versions.
    pub fn short_kind(&self) -> String {
        self.kind.replace("/msg/", "/")
    }
}

/// One message of a bag.
pub struct Message<'a> {
    /// Its topic.
    pub topic: &'a str,
    /// The time it was logged, seconds.
    pub log_time: f64,
    /// Its serialized bytes.
    pub data: &'a [u8],
    /// Their wire format.
    pub wire: Wire,
}

/// An open bag, its framing checked.
pub struct Bag {
    path: String,
    len: usize,
    ros1: bool,
}

impl Bag {
    /// Open `path`: `.mcap` (ROS 2) or `.bag` (ROS 1).
    pub fn open(path: &Path) -> Result<Bag> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        let ros1 = match ext.as_deref() {
            Some("mcap") => false,
            Some("bag") => true,
            _ => {
                return Err(Error::input(format!(
                    "--bag {}: expected a ROS 2 .mcap or a ROS 1 .bag file",
                    path.display()
                )));
            }
        };
        let file = std::fs::File::open(path).map_err(|e| Error::user_io(path, e))?;
        // Safety: the file is only read; a bag rewritten while `assess` reads it is the user's
        // to avoid, as with any reader of a memory-mapped file. The map is dropped after the
        // check, so its pages leave the process's memory.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::user_io(path, e))?;
        let bag = Bag { path: path.display().to_string(), len: map.len(), ros1 };
        if ros1 {
            ros1_index_pos(&map).map_err(|e| bag.bad(e))?;
        } else {
            mcap_check::check(&map).map_err(|e| bag.bad(e))?;
        }
        Ok(bag)
    }

    fn bad(&self, what: impl std::fmt::Display) -> Error {
        Error::input(format!("--bag {}: {}", self.path, sylva_core::one_line(&what.to_string())))
    }

    /// `f`, whose bag library may assert on malformed input, with a panic turned into an
    /// error: a bad file gets a one-line message, never a crash.
    fn caught<T>(&self, f: impl FnOnce() -> Result<T>) -> Result<T> {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
            .unwrap_or_else(|_| Err(self.bad("malformed: the bag reader stopped on it")))
    }

    /// Every topic with its type and message count, sorted by name.
    pub fn topics(&self) -> Result<Vec<Topic>> {
        let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
        let mut add = |name: &str, kind: &str, n: u64| {
            topics
                .entry(name.to_string())
                .or_insert_with(|| Topic { name: name.into(), kind: kind.into(), count: 0 })
                .count += n;
        };
        self.caught(|| {
            if self.ros1 {
                self.each_ros1(&mut |conn, _, _| add(&conn.0, &conn.1, 1))
            } else {
                self.each_mcap(&mut |m| {
                    let kind = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
                    add(&m.channel.topic, kind, 1);
                    Ok(())
                })
            }
        })?;
        Ok(topics.into_values().collect())
    }

    /// Call `f` with every message on one of `topics`, in file order.
    pub fn each(&self, topics: &[&str], f: &mut dyn FnMut(Message) -> Result<()>) -> Result<()> {
        self.caught(|| self.each_unguarded(topics, f))
    }

    fn each_unguarded(&self, topics: &[&str], f: &mut dyn FnMut(Message) -> Result<()>) -> Result<()> {
        if self.ros1 {
            let mut err = None;
            self.each_ros1(&mut |conn, time, data| {
                if err.is_none() && topics.contains(&conn.0.as_str()) {
                    let m = Message { topic: &conn.0, log_time: time as f64 * 1e-9, data, wire: Wire::Ros1 };
                    if let Err(e) = f(m) {
                        err = Some(e);
                    }
                }
            })?;
            return err.map_or(Ok(()), Err);
        }
        self.each_mcap(&mut |m| {
            if !topics.contains(&m.channel.topic.as_str()) {
                return Ok(());
            }
            if m.channel.message_encoding != "cdr" {
                return Err(self.bad(format!(
                    "topic {} is encoded as `{}`; ROS 2 messages are `cdr`",
                    m.channel.topic, m.channel.message_encoding
                )));
            }
            f(Message {
                topic: &m.channel.topic,
                log_time: m.log_time as f64 * 1e-9,
                data: &m.data,
                wire: Wire::Cdr,
            })
        })
    }

    /// Every message of an MCAP file, streamed through the `mcap` crate's sans-io reader: each
    /// chunk inflated whole and its CRC checked before its records are parsed, and every record
    /// (an inflated chunk included) at most 32 times the file's size plus 8 MiB, so a damaged
    /// length is an error, not a request for gigabytes.
    fn each_mcap(&self, f: &mut dyn FnMut(&mcap::Message) -> Result<()>) -> Result<()> {
        use mcap::sans_io::{LinearReaderOptions, MessageReadEvent, MessageReader};
        use std::io::Read;
        let limit = 32 * self.len + (8 << 20);
        let mut file = std::fs::File::open(&self.path).map_err(|e| self.bad(e))?;
        let options =
            LinearReaderOptions::default().with_record_length_limit(limit).with_prevalidate_chunk_crcs(true);
        let mut reader = MessageReader::new_with_options(options);
        let mut pos = 0;
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| self.bad(e))? {
                MessageReadEvent::ReadRequest(n) => {
                    let k = n.min(self.len - pos);
                    file.read_exact(reader.insert(k)).map_err(|e| self.bad(e))?;
                    reader.notify_read(k);
                    pos += k;
                }
                MessageReadEvent::Message(m) => f(&m)?,
            }
        }
        Ok(())
    }

    /// Every ROS 1 message as ((topic, type), time ns, bytes), connections taken from the
    /// chunks' own connection records.
    fn each_ros1(&self, f: &mut dyn FnMut(&Connection, u64, &[u8])) -> Result<()> {
        use rosbag::{ChunkRecord, MessageRecord};
        let bag = rosbag::RosBag::new(&self.path).map_err(|e| self.bad(e))?;
        let mut conns: BTreeMap<u32, Connection> = BTreeMap::new();
        for rec in bag.chunk_records() {
            let ChunkRecord::Chunk(chunk) = rec.map_err(|e| self.bad(e))? else { continue };
            for msg in chunk.messages() {
                match msg.map_err(|e| self.bad(e))? {
                    MessageRecord::Connection(c) => {
                        conns.insert(c.id, (c.topic.to_string(), c.tp.to_string()));
                    }
                    MessageRecord::MessageData(m) => {
                        let conn = conns.get(&m.conn_id).ok_or_else(|| {
                            self.bad(format!("a message on connection {} before its record", m.conn_id))
                        })?;
                        f(conn, m.time, m.data);
                    }
                }
            }
        }
        Ok(())
    }
}
