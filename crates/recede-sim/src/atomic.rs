//! Safe output files: names confined to the output directory, and atomic
//! writes (a reader sees the old file or the complete new one, never half).
//!
//! [`out_path`] accepts only a plain file name (one path component: no
//! separator, no `..`, not absolute, no NUL or control character, not
//! hidden, at most [`MAX_NAME_LEN`] bytes). [`AtomicFile`] writes to a
//! temporary file in the destination's directory, then `fsync`s it, renames
//! it over the destination and `fsync`s the directory; dropped without
//! [`AtomicFile::commit`] (an error, a panic, an interrupt) it removes the
//! temporary file and leaves the destination as it was. The rename replaces
//! a symbolic link at the destination rather than writing through it.

use crate::error::{Result, SimError};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Longest output file name (bytes); file systems allow 255, and callers
/// append suffixes such as `-states.svg`.
pub const MAX_NAME_LEN: usize = 200;

/// Checks that `name` is a plain file name.
///
/// # Errors
/// [`SimError::OutputName`] saying what is wrong.
pub fn check_file_name(name: &str) -> Result<()> {
    let bad = |reason: &str| {
        Err(SimError::OutputName {
            name: name.to_string(),
            reason: format!("{reason}; an output name must be a plain file name (letters, digits, `-`, `_`, `.`), not a path"),
        })
    };
    if name.is_empty() {
        return bad("empty");
    }
    if name.len() > MAX_NAME_LEN {
        return bad(&format!("{} bytes, longer than {MAX_NAME_LEN}", name.len()));
    }
    if name.contains('\0') {
        return bad("contains a NUL byte");
    }
    if name.chars().any(char::is_control) {
        return bad("contains a control character");
    }
    if name.contains('/') || name.contains('\\') {
        return bad("contains a path separator");
    }
    if name == "." || name == ".." || name.contains("..") {
        return bad("contains `..`");
    }
    if name.starts_with('.') {
        return bad("starts with `.` (hidden file)");
    }
    if Path::new(name).is_absolute() || name.contains(':') {
        return bad("is absolute or has a drive/stream prefix (`:`)");
    }
    Ok(())
}

/// `out_dir/name` after checking that `name` is a plain file name, so the
/// file lands inside `out_dir`.
///
/// # Errors
/// [`SimError::OutputName`] (see [`check_file_name`]).
pub fn out_path(out_dir: &Path, name: &str) -> Result<PathBuf> {
    check_file_name(name)?;
    Ok(out_dir.join(name))
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A file being written atomically (see the module docs).
#[derive(Debug)]
pub struct AtomicFile {
    dest: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `dest`: creates a fresh temporary file beside it.
    ///
    /// # Errors
    /// [`SimError::Io`] naming `dest` if the temporary file cannot be created.
    pub fn create(dest: &Path) -> Result<AtomicFile> {
        let dir = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let base = dest
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| {
                SimError::io(
                    dest,
                    std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path"),
                )
            })?;
        // A few attempts with distinct names; create_new never clobbers.
        let mut last_err = None;
        for _ in 0..16 {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let tmp = dir.join(format!(".{base}.{}.{n}.tmp", std::process::id()));
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
            {
                Ok(f) => {
                    return Ok(AtomicFile {
                        dest: dest.to_path_buf(),
                        tmp,
                        file: Some(BufWriter::new(f)),
                    })
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last_err = Some(e),
                Err(e) => return Err(SimError::io(dest, e)),
            }
        }
        Err(SimError::io(
            dest,
            last_err.unwrap_or_else(|| std::io::Error::other("no temporary name")),
        ))
    }

    /// The destination.
    pub fn path(&self) -> &Path {
        &self.dest
    }

    /// Flushes, `fsync`s, renames over the destination and `fsync`s the
    /// directory.
    ///
    /// # Errors
    /// [`SimError::Io`] naming the destination; the temporary file is
    /// removed and the destination left as it was.
    pub fn commit(mut self) -> Result<()> {
        let io = |e| SimError::io(&self.dest, e);
        let w = self
            .file
            .take()
            .ok_or_else(|| io(std::io::Error::other("already committed")))?;
        let f = w.into_inner().map_err(|e| io(e.into_error()))?;
        f.sync_all().map_err(io)?;
        drop(f);
        std::fs::rename(&self.tmp, &self.dest).map_err(io)?;
        // The rename is durable once the directory is synced; a directory
        // that cannot be opened for that (some platforms) is not an error.
        if let Some(dir) = self.dest.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.file.as_mut() {
            Some(f) => f.write(buf),
            None => Err(std::io::Error::other("already committed")),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self.file.as_mut() {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` atomically.
///
/// # Errors
/// [`SimError::Io`] naming `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|e| SimError::io(path, e))?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("recede-atomic-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{e}"));
        d
    }

    #[test]
    fn names_that_leave_the_directory_are_refused() {
        let out = Path::new("out");
        for bad in [
            "",
            "../x",
            "..",
            ".",
            "a/b",
            "/etc/passwd",
            "a\\b",
            "x\0y",
            "a..b",
            ".hidden",
            "c:evil",
            "tab\there",
        ] {
            let e = out_path(out, bad).unwrap_err();
            assert!(matches!(e, SimError::OutputName { .. }), "{bad:?} gave {e}");
        }
        let long = "x".repeat(MAX_NAME_LEN + 1);
        assert!(out_path(out, &long).is_err());
        for good in ["run", "pendulum-linear.csv", "heli_q1-rt.json", "Ü-ß"] {
            assert_eq!(
                out_path(out, good).unwrap_or_else(|e| panic!("{e}")),
                out.join(good)
            );
        }
    }

    #[test]
    fn a_write_is_all_or_nothing() {
        let d = dir("aon");
        let p = d.join("f.csv");
        write_atomic(&p, b"old\n").unwrap_or_else(|e| panic!("{e}"));
        {
            // Abandoned half-way (an error or interrupt while writing).
            let mut f = AtomicFile::create(&p).unwrap_or_else(|e| panic!("{e}"));
            f.write_all(b"new but unfinish")
                .unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(std::fs::read(&p).unwrap_or_default(), b"old\n");
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap_or_else(|e| panic!("{e}"))
            .filter_map(|e| e.ok())
            .map(|e| e.file_name())
            .collect();
        assert_eq!(left.len(), 1, "temporary file left behind: {left:?}");
        write_atomic(&p, b"new\n").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(std::fs::read(&p).unwrap_or_default(), b"new\n");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_at_the_destination_is_replaced_not_followed() {
        let d = dir("link");
        let victim = d.join("victim.txt");
        std::fs::write(&victim, b"precious").unwrap_or_else(|e| panic!("{e}"));
        let p = d.join("out.csv");
        std::os::unix::fs::symlink(&victim, &p).unwrap_or_else(|e| panic!("{e}"));
        write_atomic(&p, b"data").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(std::fs::read(&victim).unwrap_or_default(), b"precious");
        assert_eq!(std::fs::read(&p).unwrap_or_default(), b"data");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_missing_directory_is_an_error_naming_the_file() {
        let p = std::env::temp_dir().join("recede-no-such-dir-xyz/f.csv");
        let e = write_atomic(&p, b"x").unwrap_err().to_string();
        assert!(e.contains("recede-no-such-dir-xyz"), "{e}");
    }
}
