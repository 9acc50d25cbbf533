//! The `qavoid` binary: parse the command line and run one command. Errors are printed with
//! their whole chain and exit with code 2 (bad input) or 1 (a failure while running).
//!
//! The command line (`cli`) and the commands (`commands`) live here, in the binary, not in the
//! library: the library exports no `anyhow` or `clap` types.

mod cli;
mod commands;
#[cfg(test)]
mod docs_check;

use clap::Parser;

fn main() {
    let cli = cli::Cli::parse();
    cli::init_tracing(cli.verbose, cli.quiet);
    if let Err(e) = cli::run(cli) {
        eprintln!("error: {}", cli::error_text(&e));
        std::process::exit(cli::exit_code(&e));
    }
}
