//! Loading TOML configuration with errors that name the file, the field and what is allowed.
//!
//! Every config struct in the workspace is `serde` with `deny_unknown_fields`, loaded through
//! [`load_toml`] and then validated once with [`Check`]. Both crates use these helpers.

use std::path::{Path, PathBuf};

/// A configuration file could not be used: which file, which field, and what to do.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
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
    #[error("cannot write {path}: {source}")]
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

/// Reads and parses a TOML file into `T` (no validation: call the type's `validate`).
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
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

/// Writes `contents` to `path` atomically: a temporary file in the same directory, then rename,
/// so a crash never leaves a half-written file behind.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), ConfigError> {
    let err = |source| ConfigError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(err)?;
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{file_name}.tmp{}", std::process::id()));
    std::fs::write(&tmp, contents).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })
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
}
