//! Whole files decompressed by their magic bytes (bzip2 on every core, gzip), within the limit
//! on decompressed data.

use crate::base::bzip2_blocks::{self, Decoded};
use crate::base::limits::{self, LimitedReadError};
use crate::error::{Error, Result};
use std::convert::Infallible;
use std::path::Path;

/// Reads a file fully, decompressing bzip2 (`BZh`) or gzip (`1f 8b`) by magic bytes, to at
/// most [`limits::max_decompressed_bytes`].
pub fn read_decompressed(path: &Path) -> Result<Vec<u8>> {
    let raw = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    decompress(path, raw, limits::max_decompressed_bytes()?)
}

fn decompress(path: &Path, raw: Vec<u8>, limit: u64) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let (format, result) = if raw.starts_with(b"BZh") {
        out.reserve((raw.len() * 8).min(limit as usize));
        let threads = super::cores::available_cores();
        let in_parallel = bzip2_blocks::decode_parallel(&raw, limit, threads, |block| {
            out.extend_from_slice(block);
            Ok::<(), Infallible>(())
        });
        match in_parallel {
            Decoded::Done => return Ok(out),
            Decoded::TooLarge => ("bzip2", Err(LimitedReadError::TooLarge)),
            Decoded::Sink(never) => match never {},
            Decoded::Unsplit => {
                out.clear();
                let decoder = bzip2::read::MultiBzDecoder::new(&raw[..]);
                ("bzip2", limits::read_limited(decoder, limit, &mut out))
            }
        }
    } else if raw.starts_with(&[0x1f, 0x8b]) {
        out.reserve((raw.len() * 6).min(limit as usize));
        let decoder = flate2::read::MultiGzDecoder::new(&raw[..]);
        ("gzip", limits::read_limited(decoder, limit, &mut out))
    } else {
        return Ok(raw);
    };
    match result {
        Ok(()) => Ok(out),
        Err(LimitedReadError::Io(e)) => Err(Error::file(
            path,
            format!("corrupt or truncated {format} data: {e}"),
        )),
        Err(LimitedReadError::TooLarge) => Err(Error::file(
            path,
            limits::too_large(&format!("{format} data"), limit),
        )),
    }
}
