//! Loading TOML configuration with errors that name the file, the field and what is allowed.
//!
//! Every config struct in the workspace is `serde` with `deny_unknown_fields`, loaded through
//! [`load_toml`] and then validated once with [`Check`]. Both crates use these helpers.

use std::path::{Path, PathBuf};

/// A configuration file could not be used: which file, which field, and what to do.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read (missing, a directory, no permission, too large, not text).
    #[error("cannot read {path}: {source}{hint}", hint = read_hint(source))]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML for this structure (unknown field, wrong type, missing field).
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A value is outside its allowed range.
    #[error("{path}: field `{field}` = {value}: {allowed}")]
    Invalid {
        path: PathBuf,
        field: String,
        value: String,
        allowed: String,
    },
    /// The file could not be written.
    #[error("cannot write {path}: {source}{hint}", hint = write_hint(source))]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl ConfigError {
    /// The same error, attributed to another file (used when a struct was validated before its
    /// path was known).
    pub fn with_path(self, p: &Path) -> Self {
        match self {
            ConfigError::Invalid {
                field,
                value,
                allowed,
                ..
            } => ConfigError::Invalid {
                path: p.to_path_buf(),
                field,
                value,
                allowed,
            },
            ConfigError::Parse { message, .. } => ConfigError::Parse {
                path: p.to_path_buf(),
                message,
            },
            other => other,
        }
    }
}

/// The largest text file any loader reads, bytes. Config, world and Q-table files are
/// kilobytes to a few megabytes; the limit keeps a wrong path (a disk image, `/dev/zero`) from
/// eating the memory of a companion computer.
pub const MAX_INPUT_BYTES: u64 = 64 * 1024 * 1024;

/// What to do about a read error, appended to its message.
fn read_hint(e: &std::io::Error) -> &'static str {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::NotFound => " (check the path)",
        K::PermissionDenied => " (check the file's permissions)",
        K::IsADirectory => " (give the path of a file inside it)",
        K::InvalidData => " (a text file is expected: is this the right file?)",
        K::FileTooLarge => " (is this the right file?)",
        _ => "",
    }
}

/// What to do about a write error, appended to its message.
fn write_hint(e: &std::io::Error) -> &'static str {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::NotFound => " (check that the directory exists)",
        K::PermissionDenied | K::ReadOnlyFilesystem => {
            " (check the directory's permissions, or choose another output path)"
        }
        K::IsADirectory => " (a directory is in the way: give a file path)",
        K::NotADirectory => " (a file is in the way of the directory: choose another path)",
        K::StorageFull => " (the disk is full)",
        _ => "",
    }
}

/// Reads a whole text file: it must be a regular file (not a directory or a device), at most
/// [`MAX_INPUT_BYTES`], and UTF-8. Every problem is a [`ConfigError::Read`] naming the file.
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let err = |source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(err)?;
    if meta.is_dir() {
        return Err(err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory, not a file",
        )));
    }
    if meta.len() > MAX_INPUT_BYTES {
        return Err(err(too_large(meta.len())));
    }
    let file = std::fs::File::open(path).map_err(err)?;
    // `take` as well as the size check: devices and pipes report a length of 0.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(err)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(err(too_large(bytes.len() as u64)));
    }
    String::from_utf8(bytes).map_err(|e| {
        err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        ))
    })
}

fn too_large(len: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::FileTooLarge,
        format!("{len} bytes or more; the limit is {MAX_INPUT_BYTES} bytes"),
    )
}

/// Reads and parses a TOML file into `T` (no validation: call the type's `validate`).
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = read_text(path)?;
    parse_toml(&text, path)
}

/// Parses TOML text that came from `path` (used for error messages only).
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// Writes `contents` to `path` atomically: a temporary file in the same directory, synced to
/// disk, then renamed over `path`. A crash, a Ctrl-C or an error never leaves a half-written
/// file at `path`, and never replaces a good file there with a bad one; on an error the
/// temporary file is removed.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), ConfigError> {
    write_atomic_with(path, |tmp| std::fs::write(tmp, contents))
}

/// [`write_atomic`] for writers that want a path (a PNG encoder, a plotting backend): `write`
/// writes the whole file at the temporary path it is given; it is then synced and renamed over
/// `path`. A `write` error becomes a [`ConfigError::Write`] naming `path`.
pub fn write_atomic_with<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), ConfigError> {
    let err = write_error(path);
    refuse_dir(path)?;
    let dir = parent_dir(path);
    std::fs::create_dir_all(dir).map_err(err)?;
    let tmp = temp_path(path);
    let result = write(&tmp)
        .map_err(|e| std::io::Error::other(e.to_string()))
        .and_then(|()| std::fs::File::open(&tmp)?.sync_all())
        .and_then(|()| std::fs::rename(&tmp, path));
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })
}

/// A write error naming `path`, from the I/O error that stopped it.
fn write_error(path: &Path) -> impl Fn(std::io::Error) -> ConfigError + Copy + '_ {
    move |source| ConfigError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// A file cannot be written where a directory stands: refused before anything is created.
fn refuse_dir(path: &Path) -> Result<(), ConfigError> {
    if path.is_dir() {
        return Err(write_error(path)(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory",
        )));
    }
    Ok(())
}

/// The directory a file path lives in (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A temporary name beside `path`, unique per process and call (two threads writing the same
/// file never share one); it keeps the extension, so encoders that look at it still work.
fn temp_path(path: &Path) -> PathBuf {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let stem = path
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    parent_dir(path).join(format!(".{stem}.tmp{}-{n}{ext}", std::process::id()))
}

/// Checks, before any work is done, that a file can be written at `path`: it is not a
/// directory, and its directory accepts new files, or can be created (a probe file is created
/// and removed in the nearest directory that exists; nothing else is created). Commands call this for every output path first, so a bad path is
/// refused in milliseconds, not after a long training run or a flight.
pub fn check_output_file(path: &Path) -> Result<(), ConfigError> {
    refuse_dir(path)?;
    probe_dir(parent_dir(path)).map_err(write_error(path))
}

/// Checks that `dir` is (or can be created as) a directory that accepts new files, without
/// creating it.
pub fn check_output_dir(dir: &Path) -> Result<(), ConfigError> {
    if dir.exists() && !dir.is_dir() {
        return Err(ConfigError::Write {
            path: dir.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotADirectory,
                "is a file, not a directory",
            ),
        });
    }
    probe_dir(dir).map_err(|source| ConfigError::Write {
        path: dir.to_path_buf(),
        source,
    })
}

/// Can files be created in `dir`, or in the directory that creating `dir` would start from?
/// Nothing is left behind: a missing `dir` is not created (its nearest existing ancestor is
/// probed instead), and the probe file is removed.
fn probe_dir(dir: &Path) -> std::io::Result<()> {
    let mut existing = dir;
    while !existing.as_os_str().is_empty() && !existing.exists() {
        existing = existing.parent().unwrap_or(Path::new(""));
    }
    if existing.as_os_str().is_empty() {
        existing = Path::new(".");
    }
    if !existing.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::NotADirectory,
            format!("{} is a file, not a directory", existing.display()),
        ));
    }
    let probe = temp_path(&existing.join("probe"));
    std::fs::File::create(&probe)?;
    std::fs::remove_file(&probe)
}

/// Range checks that produce [`ConfigError::Invalid`] naming the field. `path` is the file the
/// values came from (or a placeholder such as `<built-in>`).
pub struct Check<'a> {
    pub path: &'a Path,
}

impl<'a> Check<'a> {
    pub fn new(path: &'a Path) -> Self {
        Self { path }
    }

    fn invalid(&self, field: &str, value: impl ToString, allowed: String) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            value: value.to_string(),
            allowed,
        }
    }

    /// `lo <= v <= hi` and finite.
    pub fn range(&self, field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(field, v, format!("must be a number in [{lo}, {hi}]")))
        }
    }

    /// `v > 0` and finite.
    pub fn positive(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, v, "must be a finite number > 0".into()))
        }
    }

    /// `0 < v <= hi` and finite (a size: zero is meaningless, and a bound keeps a typo such as
    /// `1e30` from being taken literally).
    pub fn positive_max(&self, field: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(field, v, format!("must be a finite number > 0 and <= {hi}")))
        }
    }

    /// `v >= 0` and finite.
    pub fn non_negative(&self, field: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, v, "must be a finite number >= 0".into()))
        }
    }

    /// Integer `lo <= v <= hi`.
    pub fn int_range(&self, field: &str, v: u64, lo: u64, hi: u64) -> Result<(), ConfigError> {
        if v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(field, v, format!("must be an integer in [{lo}, {hi}]")))
        }
    }

    /// A custom condition with its own explanation.
    pub fn require(
        &self,
        ok: bool,
        field: &str,
        value: impl ToString,
        allowed: &str,
    ) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(self.invalid(field, value, allowed.to_string()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct T {
        a: f64,
    }

    #[test]
    fn unknown_field_names_file_and_field() {
        let e = parse_toml::<T>("a = 1.0\nb = 2", Path::new("x.toml")).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("x.toml") && s.contains('b'), "{s}");
    }

    #[test]
    fn range_error_names_field_and_range() {
        let c = Check::new(Path::new("p.toml"));
        let s = c.range("alpha", 2.0, 0.0, 1.0).unwrap_err().to_string();
        assert!(
            s.contains("p.toml") && s.contains("alpha") && s.contains("[0, 1]"),
            "{s}"
        );
        assert!(c.range("alpha", f64::NAN, 0.0, 1.0).is_err());
    }

    #[test]
    fn atomic_write_leaves_no_temp() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("sub/f.json");
        write_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        let n = std::fs::read_dir(p.parent().unwrap()).unwrap().count();
        assert_eq!(n, 1);
    }

    /// Is the process able to read a file whose permissions are 000? (root is)
    pub(crate) fn permissions_are_enforced(dir: &Path) -> bool {
        use std::os::unix::fs::PermissionsExt;
        let p = dir.join(".perm-probe");
        std::fs::write(&p, b"x").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o000)).unwrap();
        let enforced = std::fs::read(&p).is_err();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::fs::remove_file(&p).unwrap();
        enforced
    }

    #[test]
    fn unreadable_paths_name_the_file_and_say_what_to_do() {
        let d = tempfile::tempdir().unwrap();
        // GIVEN a missing file, a directory, a file too large, a binary file
        let missing = d.path().join("missing.toml");
        let e = read_text(&missing).unwrap_err().to_string();
        assert!(
            e.contains("missing.toml") && e.contains("check the path"),
            "{e}"
        );
        let e = load_toml::<T>(d.path()).unwrap_err().to_string();
        assert!(
            e.contains("is a directory") && e.contains("file inside"),
            "{e}"
        );
        let big = d.path().join("big.toml");
        std::fs::File::create(&big)
            .unwrap()
            .set_len(MAX_INPUT_BYTES + 1)
            .unwrap();
        let e = read_text(&big).unwrap_err().to_string();
        assert!(e.contains("big.toml") && e.contains("limit"), "{e}");
        // (an endless device reports length 0: the read itself stops at the limit)
        if Path::new("/dev/zero").exists() {
            let e = read_text(Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(e.contains("/dev/zero") && e.contains("limit"), "{e}");
        }
        let bin = d.path().join("bin.toml");
        std::fs::write(&bin, [b'a', b'=', 0xff, 0xfe, 0x00]).unwrap();
        let e = load_toml::<T>(&bin).unwrap_err().to_string();
        assert!(e.contains("bin.toml") && e.contains("not UTF-8"), "{e}");
        // AND a file without read permission (root reads anything: then only say so)
        if permissions_are_enforced(d.path()) {
            use std::os::unix::fs::PermissionsExt;
            let p = d.path().join("secret.toml");
            std::fs::write(&p, "a = 1.0").unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o000)).unwrap();
            let e = read_text(&p).unwrap_err().to_string();
            assert!(e.contains("secret.toml") && e.contains("permission"), "{e}");
        } else {
            eprintln!("note: running as root, permission-denied reads are not testable here");
        }
    }

    #[test]
    fn a_failed_atomic_write_keeps_the_old_file_and_leaves_no_temp() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("table.json");
        write_atomic(&p, b"good").unwrap();
        // WHEN a writer fails half-way through
        let r = write_atomic_with(&p, |tmp| {
            std::fs::write(tmp, b"half")?;
            Err::<(), _>(std::io::Error::other("disk on fire"))
        });
        // THEN the error names the file, the old contents stay, no temporary is left
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains("table.json") && e.contains("disk on fire"),
            "{e}"
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"good");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn output_paths_that_cannot_be_written_are_refused_up_front() {
        let d = tempfile::tempdir().unwrap();
        // an existing directory in place of the file
        let e = write_atomic(d.path(), b"x").unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        assert!(check_output_file(d.path()).is_err());
        // a file in place of the directory
        let f = d.path().join("file");
        std::fs::write(&f, b"x").unwrap();
        let e = write_atomic(&f.join("out.json"), b"x")
            .unwrap_err()
            .to_string();
        assert!(e.contains("out.json") || e.contains("file"), "{e}");
        let e = check_output_file(&f.join("out.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("file"), "{e}");
        let e = check_output_dir(&f).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        // a missing directory is fine (writing creates it); checking creates nothing
        let sub = d.path().join("new/dir");
        check_output_file(&sub.join("q.json")).unwrap();
        check_output_dir(&sub).unwrap();
        assert!(!d.path().join("new").exists());
        // a read-only directory (not testable as root)
        if permissions_are_enforced(d.path()) {
            use std::os::unix::fs::PermissionsExt;
            let ro = d.path().join("ro");
            std::fs::create_dir(&ro).unwrap();
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o500)).unwrap();
            let e = check_output_file(&ro.join("q.json"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("permissions"), "{e}");
            assert!(write_atomic(&ro.join("q.json"), b"x").is_err());
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o700)).unwrap();
        } else {
            eprintln!("note: running as root, read-only directories are not testable here");
        }
    }

    #[test]
    fn deeply_nested_toml_is_an_error_not_a_stack_overflow() {
        // GIVEN 100 000 nested arrays (a fuzzer's favourite) THEN a parse error naming the file
        let text = format!("a = {}{}", "[".repeat(100_000), "]".repeat(100_000));
        let e = parse_toml::<T>(&text, Path::new("deep.toml")).unwrap_err();
        assert!(e.to_string().contains("deep.toml"), "{e}");
    }
}
