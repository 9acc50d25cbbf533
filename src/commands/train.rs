//! `qavoid train`.

/// Arguments of `qavoid train`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("`qavoid train` is not built yet")
}
