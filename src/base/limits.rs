//! The documented bounds on what a reader may allocate for one input, so that no file (corrupt,
//! truncated or hostile) can make gridslam allocate without bound.
//!
//! - **Decompressed data**: a bzip2/gzip CARMEN log, the bz2/lz4 chunks of a ROS 1 bag, the zstd
//!   chunks of an MCAP file and each deflated array of an `.npz` archive decompress to at most
//!   [`max_decompressed_bytes`] per file (default [`DEFAULT_MAX_DECOMPRESSED_BYTES`], 1 GiB;
//!   environment variable `GRIDSLAM_MAX_DECOMPRESSED_MB` to change it). A file beyond it is
//!   refused with one line naming the file, e.g. `log.gz: gzip data decompresses to more than
//!   1 GiB (the limit for decompressed data; GRIDSLAM_MAX_DECOMPRESSED_MB changes it): a
//!   corrupt file or a decompression bomb`. Uncompressed files are bounded by their own size.
//! - MAT-file variables: `dataset::mat::MAX_INFLATED_BYTES`; 2D grids: `mapping.max_map_cells`;
//!   KITTI scans and poses: `dataset::kitti`.

use std::io::Read;

/// The default limit on the decompressed data of one file: 1 GiB (the largest real inputs, the
/// CARMEN logs and ROS bags of `../shared/datasets`, decompress to under 100 MB).
pub const DEFAULT_MAX_DECOMPRESSED_BYTES: u64 = 1 << 30;

/// The environment variable that overrides [`DEFAULT_MAX_DECOMPRESSED_BYTES`] (whole MiB).
pub const MAX_DECOMPRESSED_ENV: &str = "GRIDSLAM_MAX_DECOMPRESSED_MB";

/// The limit in force on the decompressed data of one file: `GRIDSLAM_MAX_DECOMPRESSED_MB`
/// (a positive whole number of MiB) when set, else [`DEFAULT_MAX_DECOMPRESSED_BYTES`].
pub fn max_decompressed_bytes() -> crate::Result<u64> {
    match std::env::var(MAX_DECOMPRESSED_ENV) {
        Err(std::env::VarError::NotPresent) => Ok(DEFAULT_MAX_DECOMPRESSED_BYTES),
        Err(std::env::VarError::NotUnicode(_)) => Err(env_error("not UTF-8")),
        Ok(text) => match text.trim().parse::<u64>() {
            Ok(mb) if (1..=1 << 40).contains(&mb) => Ok(mb << 20),
            _ => Err(env_error(&format!("\"{text}\""))),
        },
    }
}

fn env_error(value: &str) -> crate::Error {
    crate::Error::msg(format!(
        "{MAX_DECOMPRESSED_ENV} is {value}: expected a whole number of MiB from 1 to 2^40"
    ))
}

/// `1 GiB`, `16 MiB`, `1000 bytes`.
pub fn describe_bytes(n: u64) -> String {
    if n >= 1 << 30 && n.is_multiple_of(1 << 30) {
        format!("{} GiB", n >> 30)
    } else if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else {
        format!("{n} bytes")
    }
}

/// The cause when `what` (e.g. "gzip data") decompresses to more than `limit` bytes.
pub fn too_large(what: &str, limit: u64) -> String {
    format!(
        "{what} decompresses to more than {} (the limit for decompressed data; \
         {MAX_DECOMPRESSED_ENV} changes it): a corrupt file or a decompression bomb",
        describe_bytes(limit)
    )
}

/// Why [`read_limited`] stopped.
#[derive(Debug)]
pub enum LimitedReadError {
    /// The reader failed (corrupt or truncated compressed data).
    Io(std::io::Error),
    /// More than the limit would have been read.
    TooLarge,
}

/// Appends all of `reader` to `out`, refusing to read more than `limit` bytes in total: a
/// decompressor is never asked for more, so memory stays within `limit` (plus `out`'s start).
pub fn read_limited(
    reader: impl Read,
    limit: u64,
    out: &mut Vec<u8>,
) -> Result<(), LimitedReadError> {
    let start = out.len() as u64;
    reader
        .take(limit.saturating_add(1))
        .read_to_end(out)
        .map_err(LimitedReadError::Io)?;
    if out.len() as u64 - start > limit {
        return Err(LimitedReadError::TooLarge);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_up_to_the_limit_and_refuses_one_byte_more() {
        let data = [7u8; 100];
        let mut out = Vec::new();
        read_limited(&data[..], 100, &mut out).unwrap();
        assert_eq!(out.len(), 100);
        let mut out = Vec::new();
        assert!(matches!(
            read_limited(&data[..], 99, &mut out),
            Err(LimitedReadError::TooLarge)
        ));
        // Never more than limit + 1 bytes read.
        assert_eq!(out.len(), 100);
    }

    #[test]
    fn sizes_read_as_people_write_them() {
        assert_eq!(describe_bytes(1 << 30), "1 GiB");
        assert_eq!(describe_bytes(16 << 20), "16 MiB");
        assert_eq!(describe_bytes(1000), "1000 bytes");
        assert!(
            too_large("gzip data", 1 << 30)
                .starts_with("gzip data decompresses to more than 1 GiB")
        );
    }
}
