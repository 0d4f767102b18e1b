//! ROS 1 bags, format 2.0 (<http://wiki.ros.org/Bags/Format/2.0>): after the `#ROSBAG V2.0`
//! line, records of `header_len, header, data_len, data`, the header being `field_len,
//! name=value` fields with `op` the record type. Chunks (op 5; `none`, `bz2` or `lz4`) hold
//! connection (op 7) and message (op 2) records; the index (op 4, op 6, and connections again)
//! is not needed by a reader that goes through the whole file in order, which this one does.

use super::{Collected, Wire};
use crate::base::limits::{self, LimitedReadError};
use crate::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

const OP_MESSAGE: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;

/// A header field: (name, value).
type Field<'a> = (&'a [u8], &'a [u8]);

/// One record: its header fields and data.
struct Record<'a> {
    fields: Vec<Field<'a>>,
    data: &'a [u8],
}

impl<'a> Record<'a> {
    fn field(&self, name: &str) -> Option<&'a [u8]> {
        self.fields
            .iter()
            .find(|(n, _)| *n == name.as_bytes())
            .map(|(_, v)| *v)
    }

    fn op(&self) -> Option<u8> {
        self.field("op").and_then(|v| v.first().copied())
    }

    fn u32_field(&self, name: &str) -> std::result::Result<u32, String> {
        match self.field(name) {
            Some(v) if v.len() == 4 => Ok(u32::from_le_bytes([v[0], v[1], v[2], v[3]])),
            Some(v) => Err(format!("field {name} has {} bytes, expected 4", v.len())),
            None => Err(format!("record has no {name} field")),
        }
    }

    fn string_field(&self, name: &str) -> std::result::Result<String, String> {
        let v = self
            .field(name)
            .ok_or_else(|| format!("record has no {name} field"))?;
        String::from_utf8(v.to_vec()).map_err(|_| format!("field {name} is not UTF-8"))
    }
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    bytes
        .get(at..at.checked_add(4)?)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// `name=value` fields of a record header (or of a connection record's data).
fn parse_fields(mut bytes: &[u8]) -> std::result::Result<Vec<Field<'_>>, String> {
    let mut fields = Vec::new();
    while !bytes.is_empty() {
        let len = u32_at(bytes, 0).ok_or("a header field length is cut off")? as usize;
        let field = bytes
            .get(4..4 + len)
            .ok_or("a header field is longer than its header")?;
        let eq = field
            .iter()
            .position(|&b| b == b'=')
            .ok_or("a header field has no '='")?;
        fields.push((&field[..eq], &field[eq + 1..]));
        bytes = &bytes[4 + len..];
    }
    Ok(fields)
}

/// The record at `at` and the offset after it.
fn record_at(bytes: &[u8], at: usize) -> std::result::Result<(Record<'_>, usize), String> {
    let cut = |what: &str| {
        format!(
            "truncated: the record at byte {at} ends past the end of the data ({} bytes; {what})",
            bytes.len()
        )
    };
    let header_len = u32_at(bytes, at).ok_or_else(|| cut("header length"))? as usize;
    let header_end = at + 4 + header_len;
    let header = bytes.get(at + 4..header_end).ok_or_else(|| cut("header"))?;
    let data_len = u32_at(bytes, header_end).ok_or_else(|| cut("data length"))? as usize;
    let data_end = header_end + 4 + data_len;
    let data = bytes
        .get(header_end + 4..data_end)
        .ok_or_else(|| cut("data"))?;
    let fields = parse_fields(header).map_err(|e| format!("record at byte {at}: {e}"))?;
    Ok((Record { fields, data }, data_end))
}

/// A chunk's records, decompressed. `budget`: the decompressed bytes the file may still use
/// (see [`crate::base::limits`]); the chunk's share is taken from it.
fn decompress_chunk(
    record: &Record<'_>,
    budget: &mut u64,
    limit: u64,
) -> std::result::Result<Vec<u8>, String> {
    let compression = record.string_field("compression")?;
    let size = record.u32_field("size")? as usize;
    if compression == "none" {
        if record.data.len() != size {
            return Err(format!(
                "a none chunk holds {} bytes, its header says {size}",
                record.data.len()
            ));
        }
        return Ok(record.data.to_vec());
    }
    let too_large = || limits::too_large(&format!("{compression} chunk data"), limit);
    if size as u64 > *budget {
        return Err(too_large());
    }
    // The declared size is within the budget, but still a claim: the first allocation is also
    // capped by what the compressed bytes could plausibly hold.
    let mut out = Vec::with_capacity(size.min(record.data.len().saturating_mul(16)));
    let result = match compression.as_str() {
        "bz2" => limits::read_limited(bzip2::read::BzDecoder::new(record.data), *budget, &mut out),
        "lz4" => limits::read_limited(
            lz4_flex::frame::FrameDecoder::new(record.data),
            *budget,
            &mut out,
        ),
        other => return Err(format!("chunk compression \"{other}\" is not supported")),
    };
    match result {
        Ok(()) => {}
        Err(LimitedReadError::Io(e)) => return Err(format!("corrupt {compression} chunk: {e}")),
        Err(LimitedReadError::TooLarge) => return Err(too_large()),
    }
    if out.len() != size {
        return Err(format!(
            "a {compression} chunk holds {} bytes, its header says {size}",
            out.len()
        ));
    }
    *budget -= size as u64;
    Ok(out)
}

/// Reads every message of the ROS 1 bag at `path` into `sink`.
pub(super) fn read_bag(path: &Path, sink: &mut Collected) -> Result<()> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    let limit = limits::max_decompressed_bytes()?;
    read_bytes(&bytes, sink, limit).map_err(|e| Error::file(path, e))
}

/// A ROS 1 bag in memory; compressed chunks decompress to at most `limit` bytes in all.
pub(super) fn read_bytes(
    bytes: &[u8],
    sink: &mut Collected,
    limit: u64,
) -> std::result::Result<(), String> {
    let mut budget = limit;
    if !bytes.starts_with(MAGIC) {
        return Err("not a ROS 1 bag (no #ROSBAG V2.0 line)".into());
    }
    let (header, mut at) = record_at(bytes, MAGIC.len())?;
    if header.op() != Some(OP_BAG_HEADER) {
        return Err("no bag header record after the #ROSBAG V2.0 line".into());
    }
    // A bag whose recording was not closed has index_pos 0; a cut-off one points past the end.
    let index_pos = match header.field("index_pos") {
        Some(v) => <[u8; 8]>::try_from(v)
            .map(u64::from_le_bytes)
            .map_err(|_| "the bag header's index_pos is not 8 bytes".to_string())?,
        None => return Err("the bag header has no index_pos".into()),
    };
    if index_pos > bytes.len() as u64 {
        return Err(format!(
            "truncated: the index starts at byte {index_pos} but the file has {} bytes",
            bytes.len()
        ));
    }
    let mut connections: BTreeMap<u32, (String, String)> = BTreeMap::new();
    while at < bytes.len() {
        let (record, next) = record_at(bytes, at)?;
        match record.op() {
            Some(OP_CHUNK) => {
                let chunk = decompress_chunk(&record, &mut budget, limit)
                    .map_err(|e| format!("chunk at byte {at}: {e}"))?;
                read_chunk(&chunk, &mut connections, sink)
                    .map_err(|e| format!("chunk at byte {at}: {e}"))?;
            }
            Some(OP_CONNECTION) => {
                connection(&record, &mut connections)?;
            }
            Some(OP_MESSAGE) => message(&record, &connections, sink)?,
            _ => {}
        }
        at = next;
    }
    Ok(())
}

fn read_chunk(
    chunk: &[u8],
    connections: &mut BTreeMap<u32, (String, String)>,
    sink: &mut Collected,
) -> std::result::Result<(), String> {
    let mut at = 0;
    while at < chunk.len() {
        let (record, next) = record_at(chunk, at)?;
        match record.op() {
            Some(OP_CONNECTION) => connection(&record, connections)?,
            Some(OP_MESSAGE) => message(&record, connections, sink)?,
            _ => {}
        }
        at = next;
    }
    Ok(())
}

/// A connection record: `conn` and `topic` in the header, `type` in the data's fields.
fn connection(
    record: &Record<'_>,
    connections: &mut BTreeMap<u32, (String, String)>,
) -> std::result::Result<(), String> {
    let id = record.u32_field("conn")?;
    let topic = record.string_field("topic")?;
    let data = Record {
        fields: parse_fields(record.data).map_err(|e| format!("connection {id}: {e}"))?,
        data: &[],
    };
    let msg_type = data.string_field("type")?;
    connections.insert(id, (topic, msg_type));
    Ok(())
}

fn message(
    record: &Record<'_>,
    connections: &BTreeMap<u32, (String, String)>,
    sink: &mut Collected,
) -> std::result::Result<(), String> {
    let id = record.u32_field("conn")?;
    // Writers put each connection record before the connection's first message.
    let (topic, msg_type) = connections
        .get(&id)
        .ok_or_else(|| format!("a message on connection {id}, which no record describes"))?;
    sink.message(topic, msg_type, Wire::Ros1, record.data)
}

/// Writes minimal bags for the tests.
#[cfg(test)]
pub(crate) mod write {
    fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
        out.extend(((name.len() + 1 + value.len()) as u32).to_le_bytes());
        out.extend(name.as_bytes());
        out.push(b'=');
        out.extend(value);
    }

    pub fn record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
        let mut header = Vec::new();
        for (n, v) in fields {
            field(&mut header, n, v);
        }
        out.extend((header.len() as u32).to_le_bytes());
        out.extend(header);
        out.extend((data.len() as u32).to_le_bytes());
        out.extend(data);
    }

    /// A bag with one chunk (`compression`: none, lz4 or bz2) of one connection and its messages.
    pub fn bag(topic: &str, msg_type: &str, messages: &[Vec<u8>], compression: &str) -> Vec<u8> {
        let mut chunk = Vec::new();
        let mut conn_data = Vec::new();
        field(&mut conn_data, "topic", topic.as_bytes());
        field(&mut conn_data, "type", msg_type.as_bytes());
        let conn = 0u32.to_le_bytes();
        record(
            &mut chunk,
            &[
                ("op", &[0x07]),
                ("conn", &conn),
                ("topic", topic.as_bytes()),
            ],
            &conn_data,
        );
        for m in messages {
            record(
                &mut chunk,
                &[("op", &[0x02]), ("conn", &conn), ("time", &[0; 8])],
                m,
            );
        }
        let size = (chunk.len() as u32).to_le_bytes();
        let packed = match compression {
            "lz4" => {
                use std::io::Write;
                let mut enc = lz4_flex::frame::FrameEncoder::new(Vec::new());
                enc.write_all(&chunk).unwrap();
                enc.finish().unwrap()
            }
            "bz2" => {
                use std::io::Write;
                let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
                enc.write_all(&chunk).unwrap();
                enc.finish().unwrap()
            }
            _ => chunk,
        };
        let mut out = super::MAGIC.to_vec();
        let mut chunk_record = Vec::new();
        record(
            &mut chunk_record,
            &[
                ("op", &[0x05]),
                ("compression", compression.as_bytes()),
                ("size", &size),
            ],
            &packed,
        );
        let mut header_len = Vec::new();
        record(
            &mut header_len,
            &[("op", &[0x03]), ("index_pos", &[0; 8])],
            &[],
        );
        let index_pos = (out.len() + header_len.len() + chunk_record.len()) as u64;
        record(
            &mut out,
            &[("op", &[0x03]), ("index_pos", &index_pos.to_le_bytes())],
            &[],
        );
        out.extend(chunk_record);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::messages::encode::Writer;
    use super::*;

    fn odom_message(x: f64) -> Vec<u8> {
        let mut w = Writer::new(Wire::Ros1);
        w.header(5, 0, "odom");
        w.string("base_link");
        w.pose([x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
        for _ in 0..36 {
            w.f64(0.0);
        }
        w.data
    }

    #[test]
    fn reads_plain_lz4_and_bz2_chunks() {
        for compression in ["none", "lz4", "bz2"] {
            let msgs = vec![odom_message(1.0), odom_message(2.0)];
            let bytes = write::bag("/odom", "nav_msgs/Odometry", &msgs, compression);
            let mut c = Collected::default();
            read_bytes(&bytes, &mut c, 1 << 30).unwrap();
            assert_eq!(c.types["/odom"], "nav_msgs/Odometry");
            let xs: Vec<f64> = c.odometry["/odom"]
                .iter()
                .map(|o| o.pose.translation.x)
                .collect();
            assert_eq!(xs, vec![1.0, 2.0], "{compression}");
        }
    }

    #[test]
    fn truncation_is_reported_at_every_length() {
        let bytes = write::bag("/odom", "nav_msgs/Odometry", &[odom_message(1.0)], "lz4");
        for n in 0..bytes.len() {
            let e = read_bytes(&bytes[..n], &mut Collected::default(), 1 << 30).unwrap_err();
            assert!(e.contains("truncated") || e.contains("ROS 1"), "{n}: {e}");
        }
    }

    #[test]
    fn compressed_chunks_beyond_the_limit_are_refused() {
        for compression in ["lz4", "bz2"] {
            let msgs: Vec<Vec<u8>> = (0..100).map(|i| odom_message(i as f64)).collect();
            let bytes = write::bag("/odom", "nav_msgs/Odometry", &msgs, compression);
            let mut c = Collected::default();
            read_bytes(&bytes, &mut c, 1 << 20).unwrap();
            assert_eq!(c.odometry["/odom"].len(), 100);
            // The declared size is over the limit.
            let e = read_bytes(&bytes, &mut Collected::default(), 1000).unwrap_err();
            assert!(e.contains("decompresses to more than 1000 bytes"), "{e}");
            // A chunk that claims 500 bytes but inflates to far more: stopped at the limit.
            let mut lying = bytes.clone();
            let at = lying.windows(5).position(|w| w == b"size=").unwrap() + 5;
            lying[at..at + 4].copy_from_slice(&500u32.to_le_bytes());
            let e = read_bytes(&lying, &mut Collected::default(), 1000).unwrap_err();
            assert!(e.contains("decompresses to more than 1000 bytes"), "{e}");
            let e = read_bytes(&lying, &mut Collected::default(), 1 << 20).unwrap_err();
            assert!(e.contains("its header says 500"), "{e}");
        }
    }
}
