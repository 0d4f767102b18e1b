//! Atomic outputs: files are written under a temporary name and renamed into place, and a
//! run's output folder is built under a temporary name and renamed only when complete, so a
//! failed run never leaves partial output behind.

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

/// An output folder under construction. Write into [`OutputDir::path`]; call
/// [`OutputDir::commit`] at the end. Dropping it uncommitted deletes the temporary folder.
pub struct OutputDir {
    tmp: PathBuf,
    target: PathBuf,
    committed: bool,
}

impl OutputDir {
    /// Starts building `target` (its parent folders are created). An existing `target` is
    /// replaced at commit time.
    pub fn create(target: &Path) -> Result<Self> {
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent).with_path(parent)?;
        }
        let mut name = target.file_name().unwrap_or_default().to_os_string();
        name.push(format!(".partial-{}", std::process::id()));
        let tmp = target.with_file_name(name);
        if tmp.exists() {
            fs::remove_dir_all(&tmp).with_path(&tmp)?;
        }
        fs::create_dir_all(&tmp).with_path(&tmp)?;
        Ok(Self {
            tmp,
            target: target.to_path_buf(),
            committed: false,
        })
    }

    /// Where to write the files now.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// `path().join(name)`.
    pub fn file(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    /// Where the folder will be after [`OutputDir::commit`].
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Moves the finished folder into place.
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.target.exists() {
            fs::remove_dir_all(&self.target).with_path(&self.target)?;
        }
        fs::rename(&self.tmp, &self.target).with_path(&self.target)?;
        self.committed = true;
        Ok(self.target.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            fs::remove_dir_all(&self.tmp).ok();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_dir_leaves_nothing() {
        let base = tempfile::tempdir().unwrap();
        let target = base.path().join("run");
        {
            let out = OutputDir::create(&target).unwrap();
            write_file(&out.file("a.txt"), b"x").unwrap();
        }
        assert!(!target.exists());
        assert_eq!(fs::read_dir(base.path()).unwrap().count(), 0);
    }

    #[test]
    fn committed_dir_has_files() {
        let base = tempfile::tempdir().unwrap();
        let target = base.path().join("run");
        let out = OutputDir::create(&target).unwrap();
        write_file(&out.file("a.txt"), b"x").unwrap();
        out.commit().unwrap();
        assert_eq!(fs::read(target.join("a.txt")).unwrap(), b"x");
    }
}
