//! The `srcbot` command line: the binary's edge, where errors become
//! messages. The subcommands and their handlers are in [`cli`].

mod cli;

use clap::Parser;
use std::io::Write;

fn main() {
    let args = cli::Cli::parse();
    if let Err(e) = cli::run(args) {
        // A closed stderr must not turn the error into a panic either.
        let _ = writeln!(std::io::stderr(), "error: {e:#}");
        std::process::exit(1);
    }
}
