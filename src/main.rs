//! `roadtest`: the command-line front of the benchmark. Parses arguments, prints tables
//! and progress bars, and maps failures to exit codes; the work is in the library crates
//! (`bench-core`: simulator and evaluation; `policies`: ONNX engines; `training`: the
//! demonstrations and the trainer).
//!
//! Exit codes: 0 success; 1 a run or check failed (including CI thresholds); 2 bad input
//! (a map, spec or argument that cannot be used).

mod cli;

/// mimalloc instead of the system allocator: training allocates and frees tensors of tens
/// of MB every step, which glibc's malloc hands back to the kernel and maps again (2.5 M
/// page faults, as much system time as user time in `bench train`); mimalloc keeps them in
/// its own pages. Measured in docs/training.md.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

unsafe extern "C" {
    /// `mi_option_set` of mimalloc's `mimalloc.h`, in the static library libmimalloc-sys
    /// builds (the crate declares it only behind its `extended` feature).
    fn mi_option_set(option: std::ffi::c_int, value: std::ffi::c_long);
}

/// `mi_option_purge_delay` in the v3 `mimalloc.h` that libmimalloc-sys 0.1.49 builds (the
/// Rust crate names no constant for it).
const MI_OPTION_PURGE_DELAY: std::ffi::c_int = 15;

/// Never hand freed pages back to the kernel. By default mimalloc purges memory unused for
/// a while, and a training step's tensors, freed and allocated again every step, were
/// purged and faulted back in (huge pages zeroed each time): a real `train` run spent as
/// much time in the kernel as in user space. Measured in docs/training.md. Training
/// commands only: an evaluation lets a town's ground texture go to hold less.
pub(crate) fn keep_freed_pages() {
    // SAFETY: a documented mimalloc option set to a documented value (-1: no purging);
    // options may be set at any time.
    unsafe { mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
}

use std::process::ExitCode;

use clap::Parser;

/// A policy or engine that panics fails its episode, which records the message; printing
/// Rust's full report (with a backtrace where RUST_BACKTRACE is set) for each of hundreds
/// of episodes would bury the run's output. Each distinct panic is reported once, on
/// one line, with the backtrace only where RUST_BACKTRACE asks for it.
fn quiet_panics() {
    use std::collections::HashSet;
    use std::sync::Mutex;
    static SEEN: Mutex<Option<HashSet<String>>> = Mutex::new(None);
    std::panic::set_hook(Box::new(|info| {
        let message = bench_core::panic_text(info.payload());
        let at = info
            .location()
            .map(|l| format!("{}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let key = format!("{at} {message}");
        let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
        if seen.get_or_insert_with(HashSet::new).insert(key) {
            eprintln!(
                "roadtest: a panic at {at}: {message} (an episode it ends records it; repeats are not shown)"
            );
            let trace = std::backtrace::Backtrace::capture();
            if trace.status() == std::backtrace::BacktraceStatus::Captured {
                eprintln!("{trace}");
            }
        }
    }));
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so `roadtest towns list | head` would panic on the closed
    // pipe; a command-line tool should end quietly there, as other Unix tools do.
    #[cfg(unix)]
    // SAFETY: called before any other thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    quiet_panics();
    bench_core::fsutil::set_notice_sink(|text| eprintln!("{text}"));
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", cli::error_line(&err));
            if cli::is_failed_check(&err) {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
    }
}
