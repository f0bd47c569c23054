//! `roadtest`: the command-line front of the benchmark. Parses arguments, prints tables
//! and progress bars, and maps failures to exit codes; the work is in the library crates
//! (`bench-core`: simulator and evaluation; `policies`: ONNX engines; `training`: the
//! demonstrations and the trainer).
//!
//! Exit codes: 0 success; 1 a run or check failed (including CI thresholds); 2 bad input
//! (a map, spec or argument that cannot be used).

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so `roadtest towns list | head` would panic on the closed
    // pipe; a command-line tool should end quietly there, as other Unix tools do.
    #[cfg(unix)]
    // SAFETY: called before any other thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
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
