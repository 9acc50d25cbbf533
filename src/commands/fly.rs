//! `qavoid fly`.

/// Arguments of `qavoid fly`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("`qavoid fly` is not built yet")
}
