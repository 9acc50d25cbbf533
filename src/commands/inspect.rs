//! `qavoid inspect`.

/// Arguments of `qavoid inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("`qavoid inspect` is not built yet")
}
