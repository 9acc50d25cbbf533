//! `qavoid demo`.

/// Arguments of `qavoid demo`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("`qavoid demo` is not built yet")
}
