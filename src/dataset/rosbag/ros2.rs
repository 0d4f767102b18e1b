//! ROS 2 bags: a folder with `metadata.yaml` naming its storage files (`relative_file_paths`,
//! `storage_identifier` `mcap` or `sqlite3`), read in that order; or one `.mcap` / `.db3` file.
//! Messages are CDR (`serialization_format: cdr`).

use super::{Collected, Storage, Wire};
use crate::base::limits::{self, LimitedReadError};
use crate::error::{Error, Result};
use mcap::records::Record;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What `metadata.yaml` says about the storage (only the keys used; the file is read line by
/// line, as rosbag2 writes it, rather than with a YAML library).
#[derive(Debug, Default, PartialEq)]
struct Metadata {
    storage_identifier: String,
    relative_file_paths: Vec<String>,
    compression_format: String,
}

fn unquote(s: &str) -> &str {
    let s = s.trim();
    s.strip_prefix('\'')
        .and_then(|s| s.strip_suffix('\''))
        .or_else(|| s.strip_prefix('"').and_then(|s| s.strip_suffix('"')))
        .unwrap_or(s)
}

fn parse_metadata(text: &str) -> Metadata {
    let mut meta = Metadata::default();
    let mut in_files = false;
    for line in text.lines() {
        let trimmed = line.trim();
        if in_files {
            if let Some(item) = trimmed.strip_prefix("- ") {
                meta.relative_file_paths.push(unquote(item).to_string());
                continue;
            }
            in_files = false;
        }
        if let Some((key, value)) = trimmed.split_once(':') {
            match key {
                "storage_identifier" => meta.storage_identifier = unquote(value).to_string(),
                "compression_format" => meta.compression_format = unquote(value).to_string(),
                "relative_file_paths" => in_files = true,
                _ => {}
            }
        }
    }
    meta
}

/// Reads the bag folder `dir` (with `metadata.yaml`) into `sink`.
pub(super) fn read_bag_folder(dir: &Path, sink: &mut Collected) -> Result<()> {
    let meta_path = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&meta_path).map_err(|e| Error::file(&meta_path, e))?;
    let meta = parse_metadata(&text);
    if !meta.compression_format.is_empty() {
        return Err(Error::file(
            &meta_path,
            format!(
                "compressed bag (compression_format {}): not supported, decompress it first \
                 (ros2 bag decompress)",
                meta.compression_format
            ),
        ));
    }
    let storage = match meta.storage_identifier.as_str() {
        "mcap" => Storage::Mcap,
        "sqlite3" => Storage::Sqlite,
        other => {
            return Err(Error::file(
                &meta_path,
                format!("storage_identifier \"{other}\": expected mcap or sqlite3"),
            ));
        }
    };
    if meta.relative_file_paths.is_empty() {
        return Err(Error::file(&meta_path, "no relative_file_paths"));
    }
    let files: Vec<PathBuf> = meta
        .relative_file_paths
        .iter()
        .map(|f| dir.join(f))
        .collect();
    for file in &files {
        if !file.is_file() {
            return Err(Error::file(file, "missing (listed in metadata.yaml)"));
        }
        match storage {
            Storage::Mcap => read_mcap(file, sink)?,
            _ => read_sqlite(file, sink)?,
        }
    }
    Ok(())
}

/// Reads an MCAP file, in file order.
pub(super) fn read_mcap(path: &Path, sink: &mut Collected) -> Result<()> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    let limit = limits::max_decompressed_bytes()?;
    read_mcap_bytes(&bytes, sink, limit).map_err(|e| Error::file(path, e))
}

/// Drives mcap's sans-I/O reader over `buf`, handing each record to `f`. Chunks are emitted
/// whole (decompressed by [`read_mcap_bytes`] within its limit); no record may be longer
/// than `buf`, so a corrupt length cannot make the reader allocate beyond the data.
fn for_each_record(
    buf: &[u8],
    in_chunk: bool,
    mut f: impl FnMut(Record<'_>) -> std::result::Result<(), String>,
) -> std::result::Result<(), String> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(in_chunk)
            .with_skip_end_magic(in_chunk)
            .with_emit_chunks(true)
            .with_record_length_limit(buf.len()),
    );
    let mut rest = buf;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| mcap_error(&e))? {
            LinearReadEvent::ReadRequest(need) => {
                let len = need.min(rest.len());
                reader.insert(len).copy_from_slice(&rest[..len]);
                reader.notify_read(len);
                rest = &rest[len..];
            }
            LinearReadEvent::Record { data, opcode } => {
                f(mcap::parse_record(opcode, data).map_err(|e| mcap_error(&e))?)?;
            }
        }
    }
    Ok(())
}

/// The schemas and channels read so far, and the decompressed bytes the file may still use.
struct McapState {
    schemas: BTreeMap<u16, String>,
    /// Channel id → (topic, message encoding, schema name).
    channels: BTreeMap<u16, (String, String, String)>,
    past_data_end: bool,
    budget: u64,
    limit: u64,
}

impl McapState {
    fn record(
        &mut self,
        record: Record<'_>,
        sink: &mut Collected,
        in_chunk: bool,
    ) -> std::result::Result<(), String> {
        // The summary section repeats schemas and channels; it is parsed but not used.
        if self.past_data_end {
            return Ok(());
        }
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = match c.schema_id {
                    0 => String::new(),
                    id => self.schemas.get(&id).cloned().ok_or_else(|| {
                        format!(
                            "channel {} ({}) refers to schema {id}, which no schema record \
                             before it describes",
                            c.id, c.topic
                        )
                    })?,
                };
                self.channels
                    .insert(c.id, (c.topic, c.message_encoding, schema));
            }
            Record::Message { header, data } => {
                let (topic, encoding, schema) =
                    self.channels.get(&header.channel_id).ok_or_else(|| {
                        format!(
                            "message {} on channel {}, which no channel record before it \
                             describes",
                            header.sequence, header.channel_id
                        )
                    })?;
                if encoding == "cdr" {
                    sink.message(topic, schema, Wire::Cdr, &data)?;
                }
            }
            Record::Chunk { header, data } if !in_chunk => {
                let records = self.decompress_chunk(&header, &data)?;
                let records = records.as_deref().unwrap_or(&data[..]);
                for_each_record(records, true, |r| self.record(r, sink, true))?;
            }
            Record::Chunk { .. } => return Err("a chunk inside a chunk".into()),
            Record::DataEnd(_) if !in_chunk => self.past_data_end = true,
            _ => {}
        }
        Ok(())
    }

    /// A chunk's records: `None` for an uncompressed chunk (its data as it is), else the
    /// zstd-decompressed bytes, within the file's budget of decompressed data.
    fn decompress_chunk(
        &mut self,
        header: &mcap::records::ChunkHeader,
        data: &[u8],
    ) -> std::result::Result<Option<Vec<u8>>, String> {
        let size = header.uncompressed_size;
        match header.compression.as_str() {
            "" => return Ok(None),
            "zstd" => {}
            other => {
                return Err(format!(
                    "chunk compression \"{other}\" is not supported (only uncompressed and zstd \
                     chunks are read)"
                ));
            }
        }
        let too_large = || limits::too_large("zstd chunk data", self.limit);
        if size > self.budget {
            return Err(too_large());
        }
        let decoder = zstd::stream::read::Decoder::with_buffer(data)
            .map_err(|e| format!("corrupt zstd chunk: {e}"))?;
        let mut out = Vec::with_capacity((size as usize).min(data.len().saturating_mul(16)));
        match limits::read_limited(decoder, size, &mut out) {
            Ok(()) if out.len() as u64 == size => {}
            Ok(()) => {
                return Err(format!(
                    "a zstd chunk holds {} bytes, its header says {size}",
                    out.len()
                ));
            }
            Err(LimitedReadError::Io(e)) => return Err(format!("corrupt zstd chunk: {e}")),
            Err(LimitedReadError::TooLarge) => {
                return Err(format!(
                    "a zstd chunk holds more than the {size} bytes its header says"
                ));
            }
        }
        self.budget -= size;
        Ok(Some(out))
    }
}

/// An MCAP file in memory, in file order; zstd chunks decompress to at most `limit` bytes in
/// all (uncompressed and zstd chunks are read; lz4 is refused).
pub(super) fn read_mcap_bytes(
    bytes: &[u8],
    sink: &mut Collected,
    limit: u64,
) -> std::result::Result<(), String> {
    let mut state = McapState {
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        past_data_end: false,
        budget: limit,
        limit,
    };
    for_each_record(bytes, false, |r| state.record(r, sink, false))
}

/// The mcap crate's errors, with the usual cause of the common ones said plainly.
fn mcap_error(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc => {
            format!("truncated MCAP file ({e})")
        }
        mcap::McapError::BadMagic => "truncated or not an MCAP file (bad magic)".to_string(),
        _ => format!("corrupt MCAP file: {e}"),
    }
}

/// Reads a rosbag2 SQLite file (`topics` and `messages` tables), in insertion order (the
/// order it was recorded in, as the MCAP and ROS 1 readers keep).
pub(super) fn read_sqlite(path: &Path, sink: &mut Collected) -> Result<()> {
    use rusqlite::{Connection, OpenFlags};
    let db = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| Error::file(path, format!("SQLite: {e}")))?;
    read_sqlite_db(&db, sink).map_err(|e| Error::file(path, e))
}

/// A rosbag2 SQLite file in memory (SQLite's in-memory copy of it, read-only).
pub(super) fn read_sqlite_bytes(
    bytes: &[u8],
    sink: &mut Collected,
) -> std::result::Result<(), String> {
    let err = |e: rusqlite::Error| format!("SQLite: {e}");
    let mut db = rusqlite::Connection::open_in_memory().map_err(err)?;
    db.deserialize_read_exact(rusqlite::MAIN_DB, bytes, bytes.len(), true)
        .map_err(err)?;
    read_sqlite_db(&db, sink)
}

fn read_sqlite_db(
    db: &rusqlite::Connection,
    sink: &mut Collected,
) -> std::result::Result<(), String> {
    let err = |e: rusqlite::Error| format!("SQLite: {e}");
    let mut topics = std::collections::BTreeMap::new();
    let mut stmt = db
        .prepare("SELECT id, name, type, serialization_format FROM topics")
        .map_err(err)?;
    let rows = stmt
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
            ))
        })
        .map_err(err)?;
    for row in rows {
        let (id, name, msg_type, format) = row.map_err(err)?;
        topics.insert(id, (name, msg_type, format));
    }
    let mut stmt = db
        .prepare("SELECT topic_id, data FROM messages ORDER BY id")
        .map_err(err)?;
    let mut rows = stmt.query([]).map_err(err)?;
    while let Some(row) = rows.next().map_err(err)? {
        let topic_id: i64 = row.get(0).map_err(err)?;
        let Some((name, msg_type, format)) = topics.get(&topic_id) else {
            return Err(format!(
                "a message of topic id {topic_id}, which the topics table lacks"
            ));
        };
        if format != "cdr" {
            continue;
        }
        let data = row.get_ref(1).map_err(err)?;
        let data = data
            .as_blob()
            .map_err(|e| format!("{name}: message data: {e}"))?;
        sink.message(name, msg_type, Wire::Cdr, data)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_keys_as_rosbag2_writes_them() {
        let text = "rosbag2_bagfile_information:\n  compression_format: ''\n  files:\n  - duration:\n      nanoseconds: 1\n    path: a.mcap\n  relative_file_paths:\n  - a_0.mcap\n  - 'a_1.mcap'\n  storage_identifier: mcap\n  version: 8\n";
        let m = parse_metadata(text);
        assert_eq!(m.storage_identifier, "mcap");
        assert_eq!(m.relative_file_paths, vec!["a_0.mcap", "a_1.mcap"]);
        assert_eq!(m.compression_format, "");
    }

    fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
        out.push(op);
        out.extend((body.len() as u64).to_le_bytes());
        out.extend(body);
    }

    fn string(out: &mut Vec<u8>, s: &str) {
        out.extend((s.len() as u32).to_le_bytes());
        out.extend(s.as_bytes());
    }

    /// An MCAP file: a schema, a channel and `n` odometry messages in one chunk of
    /// `compression` ("" or "zstd"), its header declaring `declared` uncompressed bytes (the
    /// true size when `None`).
    fn mcap_file(n: usize, compression: &str, declared: Option<u64>) -> Vec<u8> {
        let mut inner = Vec::new();
        let mut schema = 1u16.to_le_bytes().to_vec();
        string(&mut schema, "nav_msgs/msg/Odometry");
        string(&mut schema, "ros2msg");
        schema.extend(0u32.to_le_bytes());
        record(&mut inner, 0x03, &schema);
        let mut channel = [1u16.to_le_bytes(), 1u16.to_le_bytes()].concat();
        string(&mut channel, "/odom");
        string(&mut channel, "cdr");
        channel.extend(0u32.to_le_bytes());
        record(&mut inner, 0x04, &channel);
        for i in 0..n {
            let mut w = super::super::messages::encode::Writer::new(Wire::Cdr);
            w.header(i as u32, 0, "odom");
            w.string("base_link");
            w.pose([i as f64, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
            for _ in 0..36 + 6 + 36 {
                w.f64(0.0);
            }
            let mut message = 1u16.to_le_bytes().to_vec();
            message.extend((i as u32).to_le_bytes());
            message.extend((i as u64).to_le_bytes());
            message.extend((i as u64).to_le_bytes());
            message.extend(w.data);
            record(&mut inner, 0x05, &message);
        }
        let payload = match compression {
            "zstd" => zstd::bulk::compress(&inner, 3).unwrap(),
            _ => inner.clone(),
        };
        let mut chunk = Vec::new();
        chunk.extend(0u64.to_le_bytes());
        chunk.extend(0u64.to_le_bytes());
        chunk.extend(declared.unwrap_or(inner.len() as u64).to_le_bytes());
        chunk.extend(0u32.to_le_bytes());
        string(&mut chunk, compression);
        chunk.extend((payload.len() as u64).to_le_bytes());
        chunk.extend(payload);
        let mut out = b"\x89MCAP0\r\n".to_vec();
        let mut header = Vec::new();
        string(&mut header, "ros2");
        string(&mut header, "test");
        record(&mut out, 0x01, &header);
        record(&mut out, 0x06, &chunk);
        record(&mut out, 0x0F, &0u32.to_le_bytes());
        record(&mut out, 0x02, &[0u8; 20]);
        out.extend(b"\x89MCAP0\r\n");
        out
    }

    #[test]
    fn mcap_uncompressed_and_zstd_chunks_read_alike() {
        for compression in ["", "zstd"] {
            let mut c = Collected::default();
            read_mcap_bytes(&mcap_file(50, compression, None), &mut c, 1 << 20).unwrap();
            let xs: Vec<f64> = c.odometry["/odom"]
                .iter()
                .map(|o| o.pose.translation.x)
                .collect();
            assert_eq!(xs, (0..50).map(f64::from).collect::<Vec<_>>());
        }
    }

    #[test]
    fn mcap_zstd_chunks_beyond_the_limit_are_refused() {
        let bytes = mcap_file(200, "zstd", None);
        let e = read_mcap_bytes(&bytes, &mut Collected::default(), 4096).unwrap_err();
        assert!(e.contains("decompresses to more than 4096 bytes"), "{e}");
        // A chunk that declares less than it holds stops at its declared size.
        let e = read_mcap_bytes(
            &mcap_file(200, "zstd", Some(1000)),
            &mut Collected::default(),
            1 << 20,
        )
        .unwrap_err();
        assert!(
            e.contains("more than the 1000 bytes its header says"),
            "{e}"
        );
        // One that declares far more than the limit is refused before any allocation.
        let e = read_mcap_bytes(
            &mcap_file(2, "zstd", Some(1 << 60)),
            &mut Collected::default(),
            1 << 20,
        )
        .unwrap_err();
        assert!(e.contains("decompresses to more than 1 MiB"), "{e}");
        // lz4 chunks are refused by name.
        let e = read_mcap_bytes(
            &mcap_file(2, "lz4", None),
            &mut Collected::default(),
            1 << 20,
        )
        .unwrap_err();
        assert!(
            e.contains("chunk compression \"lz4\" is not supported"),
            "{e}"
        );
    }
}
