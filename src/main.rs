//! `roadtest`: the command-line front of the benchmark. Parses arguments, prints tables
//! and progress, and maps failures to exit codes; all the work is in bench-core.
//!
//! Exit codes: 0 success; 1 a run or check failed (including CI thresholds); 2 bad input
//! (a map, spec or argument that cannot be used).

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            if cli::is_bad_input(&err) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
