//! Atomic files: written under a temporary name and renamed into place, so a failed write
//! never leaves a partial file behind (output folders: [`super::out_dir`]).

use crate::error::{Error, Result, WithPath};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` via `path.tmp` + rename.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_sibling(path);
    let mut f = fs::File::create(&tmp).with_path(&tmp)?;
    f.write_all(bytes).with_path(&tmp)?;
    f.sync_all().ok();
    drop(f);
    fs::rename(&tmp, path).with_path(path)
}

/// Writes the output of `fill` (which writes into the given temporary path) to `path`.
/// Use for encoders that want a path (PNG via `image`).
pub fn write_with(path: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = tmp_sibling(path);
    match fill(&tmp) {
        Ok(()) => fs::rename(&tmp, path).with_path(path),
        Err(e) => {
            fs::remove_file(&tmp).ok();
            Err(e)
        }
    }
}

/// Serialises `value` as pretty JSON to `path`, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| Error::file(path, e))?;
    text.push('\n');
    write_file(path, text.as_bytes())
}

fn tmp_sibling(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}
