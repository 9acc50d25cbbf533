//! What the commands share, so that no command borrows from another: the user-input error
//! (exit code 2), the environment-error classification, the `--fidelity` argument, loading a
//! `--signing-key` file, and the one shutdown future (Ctrl-C, SIGTERM, SIGHUP).

use std::path::Path;

use qavoid::config::Fidelity;

/// Marks an error as the user's input being wrong (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// `--fidelity` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FidelityArg {
    Physics,
    Kinematic,
}

impl From<FidelityArg> for Fidelity {
    fn from(f: FidelityArg) -> Self {
        match f {
            FidelityArg::Physics => Fidelity::Physics,
            FidelityArg::Kinematic => Fidelity::Kinematic,
        }
    }
}

/// An impossible start region is the user's input being wrong (exit code 2); anything else is
/// a failure while running.
pub fn classify_env_error(e: qavoid::offline::env::EnvError) -> anyhow::Error {
    match e {
        qavoid::offline::env::EnvError::NoStart { .. } => InputError(e.to_string()).into(),
        other => other.into(),
    }
}

/// Reads a `--signing-key` file; an unusable file is the user's input error (exit code 2, the
/// message names the file and never holds the key).
pub fn load_signing_key(path: &Path) -> anyhow::Result<qavoid_sitl::contract::signing::SigningKey> {
    qavoid_sitl::contract::signing::SigningKey::from_file(path)
        .map_err(|e| InputError(format!("--signing-key: {e}")).into())
}

/// Resolves at the first Ctrl-C (SIGINT), SIGTERM or SIGHUP: a service manager's stop, a
/// `timeout`, a container stop or a closed terminal end a flight as Ctrl-C does (hold or land,
/// the logs flushed, the summary), not by killing it. The handlers are installed when this is
/// called (not when first polled), so a signal while connecting is already caught; call it
/// inside the runtime. If no handler can be installed (unusual), it never resolves: the
/// command then runs until it ends or is killed. The one shutdown of `fly`, `demo`, `sitl`,
/// and `proxy`.
pub fn stop_signal() -> impl std::future::Future<Output = ()> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut signals: Vec<_> = [
            SignalKind::interrupt(),
            SignalKind::terminate(),
            SignalKind::hangup(),
        ]
        .into_iter()
        .filter_map(|k| signal(k).ok())
        .collect();
        async move {
            if signals.is_empty() {
                std::future::pending::<()>().await;
            }
            let any =
                futures_util::future::select_all(signals.iter_mut().map(|s| Box::pin(s.recv())));
            let _ = any.await;
        }
    }
    #[cfg(not(unix))]
    async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// A file the command line names by a path relative to the repository root (`configs/...`,
/// the defaults of `demo` and `sitl`): as given when it is there (from the working
/// directory), else the same path under the directory of the `qavoid` binary or one of its
/// parents (a build's `target/release/` sits two levels below the repository root), so the
/// defaults work from any directory. `None`: found in neither; the caller says so.
pub fn find_repo_file(path: &Path) -> Option<std::path::PathBuf> {
    if path.exists() || path.is_absolute() {
        return path.exists().then(|| path.to_path_buf());
    }
    let exe = std::env::current_exe().ok()?;
    exe.ancestors()
        .skip(1)
        .take(4)
        .map(|dir| dir.join(path))
        .find(|p| p.exists())
}

/// [`find_repo_file`], or the input error saying where it was looked for and what to do.
pub fn require_repo_file(path: &Path, flag: &str) -> anyhow::Result<std::path::PathBuf> {
    find_repo_file(path).ok_or_else(|| {
        let here = std::env::current_dir()
            .map(|d| d.display().to_string())
            .unwrap_or_else(|_| "the working directory".into());
        InputError(format!(
            "cannot find {} in {here} nor beside the qavoid binary: run from the repository \
             root (where configs/ is), or give {flag} FILE",
            path.display()
        ))
        .into()
    })
}

/// What a file given as a Q-table is when it is plainly something else (a TOML config, a
/// tlog, a decision log), and what to give instead; `None`: it may be a table (the table's
/// own loader then says what is wrong with it).
pub fn not_a_table(path: &Path) -> Option<String> {
    let bytes = std::fs::read(path).ok()?;
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    let start = text.trim_start();
    let what =
        if path.extension().is_some_and(|e| e == "tlog") || std::str::from_utf8(&bytes).is_err() {
            "a binary file (a tlog?)"
        } else if path.extension().is_some_and(|e| e == "toml")
            || start.starts_with('[')
            || start.starts_with('#')
            || (!start.starts_with('{') && start.contains(" = "))
        {
            "a TOML file (a training config?)"
        } else if start.starts_with('{')
            && start
                .lines()
                .nth(1)
                .is_some_and(|l| l.trim_start().starts_with('{'))
        {
            "JSON lines (a decision log?)"
        } else {
            return None;
        };
    Some(format!(
        "{} is {what}, not a Q-table: a Q-table is the `qtable.json` a training writes \
         (`qavoid train --config configs/paper.toml` prints `table: DIR/qtable.json`); give that \
         file to --qtable",
        path.display()
    ))
}
