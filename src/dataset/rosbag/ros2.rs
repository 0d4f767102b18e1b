//! ROS 2 bags: a folder with `metadata.yaml` naming its storage files (`relative_file_paths`,
//! `storage_identifier` `mcap` or `sqlite3`), read in that order; or one `.mcap` / `.db3` file.
//! Messages are CDR (`serialization_format: cdr`).

use super::{Collected, Storage, Wire};
use crate::error::{Error, Result};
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
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| Error::file(path, format!("not a readable MCAP file: {e}")))?;
    for message in stream {
        let message = message.map_err(|e| Error::file(path, mcap_error(&e)))?;
        let channel = &message.channel;
        let msg_type = channel.schema.as_ref().map_or("", |s| s.name.as_str());
        if channel.message_encoding != "cdr" {
            continue;
        }
        sink.message(&channel.topic, msg_type, Wire::Cdr, &message.data)
            .map_err(|e| Error::file(path, e))?;
    }
    Ok(())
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
    let err = |e: rusqlite::Error| Error::file(path, format!("SQLite: {e}"));
    let db = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(err)?;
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
            return Err(Error::file(
                path,
                format!("a message of topic id {topic_id}, which the topics table lacks"),
            ));
        };
        if format != "cdr" {
            continue;
        }
        let data = row.get_ref(1).map_err(err)?;
        let data = data
            .as_blob()
            .map_err(|e| Error::file(path, format!("{name}: message data: {e}")))?;
        sink.message(name, msg_type, Wire::Cdr, data)
            .map_err(|e| Error::file(path, e))?;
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
}
