//! `qavoid sitl`.

/// Arguments of `qavoid sitl`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("`qavoid sitl` is not built yet")
}
