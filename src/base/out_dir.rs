//! Output folders: the one rule every command that writes a folder follows.
//!
//! - `--out` that does not exist is built under a temporary name (`NAME.partial-PID`) beside
//!   it and renamed into place only when complete.
//! - `--out` that exists and is an earlier output of gridslam is replaced (one line on stderr
//!   says so). gridslam recognises its own folders by the marker [`MARKER`] it writes into
//!   every folder it builds: a manifest of the files it wrote. A folder holding any file the
//!   manifest does not list is not replaced.
//! - anything else (a non-empty folder gridslam did not write, a regular file, `.` or any
//!   folder that holds the current directory, a folder that holds one of the inputs) is refused
//!   before any work starts, and nothing is touched.
//! - an interrupted (SIGINT, SIGTERM) or failed run leaves no temporary folder behind, and an
//!   earlier output at `--out` stays intact.

use crate::error::{Error, Result, WithPath};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, Once};

/// The marker file gridslam writes into every output folder it builds.
pub const MARKER: &str = ".gridslam-output.json";

/// What gridslam writes into [`MARKER`].
#[derive(serde::Serialize, serde::Deserialize)]
struct Manifest {
    /// The gridslam version that wrote the folder (the field that identifies the marker).
    gridslam: String,
    /// Every file of the folder, relative to it, `/`-separated, sorted (the marker excluded).
    files: Vec<String>,
}

/// What [`check_target`] found at `--out`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// Nothing there (or an empty folder): created.
    New,
    /// An earlier gridslam output: replaced when the new one is complete.
    EarlierOutput,
}

/// Applies the rule to `target` before any work starts: `Ok` when it may be written, an error
/// naming the folder and how to proceed otherwise. `inputs` are the files and folders the
/// command reads; a target that contains one of them is refused.
pub fn check_target(target: &Path, inputs: &[&Path]) -> Result<Target> {
    let refuse = |why: &str| Err(Error::file(target, why));
    if target.as_os_str().is_empty() {
        return Err(Error::msg("--out is empty: name an output folder"));
    }
    let meta = match fs::symlink_metadata(target) {
        Ok(meta) => Some(meta),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(Error::file(target, e)),
    };
    if let Some(meta) = &meta {
        if meta.file_type().is_symlink() {
            return refuse(
                "is a symbolic link; refusing to replace it: name a new folder for --out",
            );
        }
        if !meta.is_dir() {
            return refuse(
                "exists and is not a folder; refusing to replace it: name a new folder for --out",
            );
        }
    }
    let target_abs = absolute(target)?;
    let cwd = std::env::current_dir().map_err(|e| Error::msg(format!("current folder: {e}")))?;
    if absolute(&cwd)?.starts_with(&target_abs) {
        return refuse(
            "holds the current folder; refusing to write there: name a new folder for --out",
        );
    }
    for input in inputs {
        if absolute(input)?.starts_with(&target_abs) {
            return Err(Error::file(
                target,
                format!(
                    "holds the input {}; refusing to write there: name a new folder for --out",
                    input.display()
                ),
            ));
        }
    }
    if meta.is_none() || is_empty_dir(target)? {
        return Ok(Target::New);
    }
    let Some(manifest) = read_manifest(target) else {
        return refuse(
            "exists and was not written by gridslam; refusing to replace it: move it away or name a new folder for --out",
        );
    };
    let listed: std::collections::BTreeSet<&str> =
        manifest.files.iter().map(String::as_str).collect();
    if let Some(extra) = list_files(target)?
        .iter()
        .find(|f| f.as_str() != MARKER && !listed.contains(f.as_str()))
    {
        return Err(Error::file(
            target,
            format!(
                "is an earlier gridslam output but holds {extra}, which gridslam did not write; refusing to replace it: move that file out or name a new folder for --out"
            ),
        ));
    }
    Ok(Target::EarlierOutput)
}

/// `path` made absolute and canonical where it exists (the longest existing prefix is
/// canonicalised, the rest appended), so `.`, `..` and symbolic links compare correctly.
fn absolute(path: &Path) -> Result<PathBuf> {
    let joined = std::path::absolute(path).with_path(path)?;
    let mut existing = joined.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(canonical) = fs::canonicalize(existing) {
            let mut out = canonical;
            for part in rest.iter().rev() {
                out.push(part);
            }
            return Ok(out);
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                existing = parent;
            }
            _ => return Ok(joined),
        }
    }
}

fn is_empty_dir(dir: &Path) -> Result<bool> {
    Ok(fs::read_dir(dir).with_path(dir)?.next().is_none())
}

fn read_manifest(dir: &Path) -> Option<Manifest> {
    let text = fs::read_to_string(dir.join(MARKER)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Every file below `dir`, relative, `/`-separated, sorted. Symbolic links count as files.
fn list_files(dir: &Path) -> Result<Vec<String>> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<String>) -> Result<()> {
        for entry in fs::read_dir(dir).with_path(dir)? {
            let entry = entry.with_path(dir)?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let relative = if prefix.is_empty() {
                name
            } else {
                format!("{prefix}/{name}")
            };
            if entry.file_type().with_path(entry.path())?.is_dir() {
                walk(&entry.path(), &relative, out)?;
            } else {
                out.push(relative);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    walk(dir, "", &mut files)?;
    files.sort();
    Ok(files)
}

/// An output folder under construction. Write into [`OutputDir::path`]; call
/// [`OutputDir::commit`] at the end. Dropping it uncommitted, or a SIGINT/SIGTERM, deletes the
/// temporary folder.
pub struct OutputDir {
    tmp: PathBuf,
    target: PathBuf,
    committed: bool,
}

/// Temporary folders of this process that a signal must remove (see [`on_signal`]).
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
static HANDLER: Once = Once::new();

/// On SIGINT/SIGTERM: remove every temporary folder of this process, then exit with 130.
/// An earlier output is only ever replaced by one rename, so it is either intact or replaced.
fn on_signal() {
    let live = LIVE.lock().unwrap_or_else(|e| e.into_inner());
    for tmp in live.iter() {
        fs::remove_dir_all(tmp).ok();
    }
    eprintln!("interrupted: no output written");
    std::process::exit(130);
}

fn register(tmp: &Path) {
    HANDLER.call_once(|| {
        // Without a handler (another library installed one) the Drop clean-up still runs on
        // errors; only signals would leave the temporary folder.
        ctrlc::set_handler(on_signal).ok();
    });
    LIVE.lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(tmp.to_path_buf());
}

fn unregister(tmp: &Path) {
    LIVE.lock()
        .unwrap_or_else(|e| e.into_inner())
        .retain(|p| p != tmp);
}

impl OutputDir {
    /// Checks `target` with [`check_target`] and starts building it (its parent folders are
    /// created). `inputs`: what the command reads (a target holding one is refused).
    pub fn create(target: &Path, inputs: &[&Path]) -> Result<Self> {
        check_target(target, inputs)?;
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent).with_path(parent)?;
        }
        let mut name = target.file_name().unwrap_or_default().to_os_string();
        name.push(format!(".partial-{}", std::process::id()));
        let tmp = target.with_file_name(name);
        register(&tmp);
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

    /// Writes the marker and moves the finished folder into place. An earlier gridslam output
    /// at the target is checked again (it may have changed while the run worked) and replaced;
    /// stderr says so.
    pub fn commit(mut self) -> Result<PathBuf> {
        let manifest = Manifest {
            gridslam: env!("CARGO_PKG_VERSION").to_string(),
            files: list_files(&self.tmp)?,
        };
        super::atomic::write_json(&self.tmp.join(MARKER), &manifest)?;
        let replacing = check_target(&self.target, &[])? == Target::EarlierOutput;
        if replacing {
            // Move the earlier output aside, move the new one in, then delete the earlier one:
            // the target is never missing a complete output for longer than between two renames.
            let mut name = self.target.file_name().unwrap_or_default().to_os_string();
            name.push(format!(".replaced-{}", std::process::id()));
            let aside = self.target.with_file_name(name);
            fs::rename(&self.target, &aside).with_path(&self.target)?;
            if let Err(e) = fs::rename(&self.tmp, &self.target) {
                fs::rename(&aside, &self.target).ok();
                return Err(Error::file(&self.target, e));
            }
            fs::remove_dir_all(&aside).with_path(&aside)?;
            eprintln!(
                "replaced the earlier gridslam output in {}",
                self.target.display()
            );
        } else {
            fs::rename(&self.tmp, &self.target).with_path(&self.target)?;
        }
        self.committed = true;
        unregister(&self.tmp);
        Ok(self.target.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            fs::remove_dir_all(&self.tmp).ok();
            unregister(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::atomic::write_file;

    #[test]
    fn uncommitted_dir_leaves_nothing() {
        let base = tempfile::tempdir().unwrap();
        let target = base.path().join("run");
        {
            let out = OutputDir::create(&target, &[]).unwrap();
            write_file(&out.file("a.txt"), b"x").unwrap();
        }
        assert!(!target.exists());
        assert_eq!(fs::read_dir(base.path()).unwrap().count(), 0);
    }

    #[test]
    fn committed_dir_has_files_and_marker() {
        let base = tempfile::tempdir().unwrap();
        let target = base.path().join("run");
        let out = OutputDir::create(&target, &[]).unwrap();
        write_file(&out.file("a.txt"), b"x").unwrap();
        out.commit().unwrap();
        assert_eq!(fs::read(target.join("a.txt")).unwrap(), b"x");
        let manifest = read_manifest(&target).unwrap();
        assert_eq!(manifest.files, vec!["a.txt".to_string()]);
        assert_eq!(check_target(&target, &[]).unwrap(), Target::EarlierOutput);
    }

    #[test]
    fn earlier_output_is_replaced_but_not_with_foreign_files() {
        let base = tempfile::tempdir().unwrap();
        let target = base.path().join("run");
        let out = OutputDir::create(&target, &[]).unwrap();
        write_file(&out.file("old.txt"), b"old").unwrap();
        out.commit().unwrap();
        let out = OutputDir::create(&target, &[]).unwrap();
        write_file(&out.file("new.txt"), b"new").unwrap();
        out.commit().unwrap();
        assert!(!target.join("old.txt").exists());
        assert_eq!(fs::read(target.join("new.txt")).unwrap(), b"new");
        fs::write(target.join("notes.md"), b"mine").unwrap();
        let err = check_target(&target, &[]).unwrap_err().to_string();
        assert!(err.contains("notes.md"), "{err}");
    }

    #[test]
    fn foreign_folder_file_and_input_holder_are_refused() {
        let base = tempfile::tempdir().unwrap();
        let foreign = base.path().join("thesis");
        fs::create_dir(&foreign).unwrap();
        fs::write(foreign.join("thesis.tex"), b"x").unwrap();
        assert!(check_target(&foreign, &[]).is_err());
        assert!(check_target(&foreign.join("thesis.tex"), &[]).is_err());
        let empty = base.path().join("empty");
        fs::create_dir(&empty).unwrap();
        assert_eq!(check_target(&empty, &[]).unwrap(), Target::New);
        let input = empty.join("log.clf");
        assert!(check_target(&empty, &[&input]).is_err());
        assert!(check_target(Path::new("."), &[]).is_err());
        assert!(check_target(Path::new(".."), &[]).is_err());
    }
}
