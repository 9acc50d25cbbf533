//! `qavoid eval`.

/// Arguments of `qavoid eval`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("`qavoid eval` is not built yet")
}
