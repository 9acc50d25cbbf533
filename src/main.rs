//! The `qavoid` binary: parse the command line and run one command. Errors are printed with
//! their whole chain and exit with code 2 (bad input) or 1 (a failure while running).

use clap::Parser;

fn main() {
    let cli = qavoid::cli::Cli::parse();
    qavoid::cli::init_tracing(cli.verbose, cli.quiet);
    if let Err(e) = qavoid::cli::run(cli) {
        eprintln!("error: {}", qavoid::cli::error_text(&e));
        std::process::exit(qavoid::cli::exit_code(&e));
    }
}
