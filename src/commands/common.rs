//! What the commands share, so that no command borrows from another: the user-input error
//! (exit code 2), the environment-error classification, the `--fidelity` argument, loading a
//! `--signing-key` file, and the one Ctrl-C shutdown future.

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
pub fn classify_env_error(e: qavoid::env::EnvError) -> anyhow::Error {
    match e {
        qavoid::env::EnvError::NoStart { .. } => InputError(e.to_string()).into(),
        other => other.into(),
    }
}

/// Reads a `--signing-key` file; an unusable file is the user's input error (exit code 2, the
/// message names the file and never holds the key).
pub fn load_signing_key(path: &Path) -> anyhow::Result<qavoid_sitl::contract::signing::SigningKey> {
    qavoid_sitl::contract::signing::SigningKey::from_file(path)
        .map_err(|e| InputError(format!("--signing-key: {e}")).into())
}

/// Resolves at the first Ctrl-C; if no signal handler can be installed (unusual), never: the
/// command then runs until it ends or is killed. The one shutdown of `fly`, `demo`, `sitl` and
/// `proxy`.
pub async fn ctrl_c() {
    if tokio::signal::ctrl_c().await.is_err() {
        std::future::pending::<()>().await;
    }
}
