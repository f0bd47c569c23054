//! `roadtest bench protocol`: the main job as a user runs it — `evaluate` of a protocol
//! with a policy, as a child process of this binary, once per `--jobs` value — timed,
//! with its steps/s and its peak resident memory (from `wait4`'s rusage of that child), each
//! row against the first `--jobs` value measured in the same run.

use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use anyhow::{Context as _, Result, bail};

use crate::cli::BadInput;

/// One measured run.
struct Measured {
    jobs: usize,
    wall_s: f64,
    episodes: u64,
    steps: u64,
    peak_rss_mb: Option<f64>,
}

/// The child's exit status and peak RSS (MB), waited for with `wait4`.
#[cfg(unix)]
fn wait_with_rss(child: std::process::Child) -> Result<(i32, Option<f64>)> {
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: an all-zero rusage is a valid value for wait4 to overwrite.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `pid` is our own child, not yet waited for (std's Child is not waited on
    // after this), and both out-pointers are valid for the call.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if r != pid {
        bail!(
            "waiting for evaluate (pid {pid}): {}",
            std::io::Error::last_os_error()
        );
    }
    let code = if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        -1
    };
    // Linux reports ru_maxrss in KiB.
    Ok((code, Some(usage.ru_maxrss as f64 / 1024.0)))
}

#[cfg(not(unix))]
fn wait_with_rss(mut child: std::process::Child) -> Result<(i32, Option<f64>)> {
    let status = child.wait()?;
    Ok((status.code().unwrap_or(-1), None))
}

/// `N episodes, M steps in ...` from evaluate's output.
fn episodes_and_steps(stdout: &str) -> Option<(u64, u64)> {
    let line = stdout.lines().rev().find(|l| l.contains(" steps in "))?;
    let mut words = line.split_whitespace();
    let episodes = words.next()?.parse().ok()?;
    let steps = words.nth(1)?.trim_end_matches(',').parse().ok()?;
    Some((episodes, steps))
}

fn run_once(args: &[String], jobs: usize, out: &Path) -> Result<Measured> {
    let _ = std::fs::remove_dir_all(out);
    let exe = std::env::current_exe().context("cannot find this binary to run evaluate")?;
    let mut cmd = Command::new(exe);
    cmd.arg("evaluate")
        .args(args)
        .args(["--jobs", &jobs.to_string(), "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    let started = Instant::now();
    let mut child = cmd.spawn().context("cannot start evaluate")?;
    let mut stdout = String::new();
    if let Some(mut pipe) = child.stdout.take() {
        use std::io::Read;
        pipe.read_to_string(&mut stdout)?;
    }
    let (code, peak_rss_mb) = wait_with_rss(child)?;
    let wall_s = started.elapsed().as_secs_f64();
    if code != 0 {
        bail!("evaluate --jobs {jobs} exited with {code}:\n{stdout}");
    }
    let (episodes, steps) = episodes_and_steps(&stdout).ok_or_else(|| {
        anyhow::anyhow!("evaluate printed no `N episodes, M steps` line:\n{stdout}")
    })?;
    Ok(Measured {
        jobs,
        wall_s,
        episodes,
        steps,
        peak_rss_mb,
    })
}

/// Which forms of the policy to measure besides the one evaluate runs by default.
pub struct Forms {
    /// The single graph, first (the baseline for the split form).
    pub single_graph: bool,
    /// tract's exact kernels, after the native ones.
    pub exact: bool,
}

pub fn bench_protocol(
    protocol: &str,
    policy: &str,
    engine: &str,
    jobs: &[usize],
    shard: Option<&str>,
    forms: Forms,
) -> Result<ExitCode> {
    if jobs.is_empty() || jobs.contains(&0) {
        return Err(BadInput("--jobs: a comma-separated list of positive counts".into()).into());
    }
    let mut args: Vec<String> = [
        "--protocol",
        protocol,
        "--policy",
        policy,
        "--engine",
        engine,
    ]
    .map(String::from)
    .to_vec();
    if let Some(s) = shard {
        args.extend(["--shard".to_string(), s.to_string()]);
    }
    let dir = std::env::temp_dir().join(format!("roadtest-bench-protocol-{}", std::process::id()));
    // The single graph first (the baseline), then the policy as evaluate runs it, then
    // on exact kernels.
    let mut measured: Vec<(&str, &[&str])> = Vec::new();
    if forms.single_graph {
        measured.push(("single", &["--single-graph"]));
    }
    measured.push(("as run", &[]));
    if forms.exact {
        measured.push(("exact", &["--kernels", "exact"]));
    }
    let mut rows = Vec::new();
    for (form, extra) in measured {
        let mut these = args.clone();
        these.extend(extra.iter().map(|s| s.to_string()));
        for &j in jobs {
            eprintln!("bench protocol: evaluate --jobs {j} ({form}) ...");
            rows.push((form, run_once(&these, j, &dir.join(format!("jobs-{j}")))?));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "bench protocol: evaluate --protocol {protocol} --policy {policy} --engine {engine}{} on {cores} cores",
        shard.map_or(String::new(), |s| format!(" --shard {s}"))
    );
    println!(
        "{:>8} {:>5} {:>10} {:>10} {:>12} {:>10} {:>14} {:>12}",
        "form", "jobs", "episodes", "wall s", "steps/s", "x first", "peak RSS MB", "RSS x first"
    );
    let base = &rows[0].1;
    for (form, r) in &rows {
        let rss = r.peak_rss_mb.map_or("n/a".into(), |m| format!("{m:.0}"));
        let rss_ratio = match (r.peak_rss_mb, base.peak_rss_mb) {
            (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
            _ => "n/a".into(),
        };
        println!(
            "{:>8} {:>5} {:>10} {:>10.1} {:>12.0} {:>10.2} {:>14} {:>12}",
            form,
            r.jobs,
            r.episodes,
            r.wall_s,
            r.steps as f64 / r.wall_s,
            base.wall_s / r.wall_s,
            rss,
            rss_ratio
        );
    }
    println!("(wall time includes start-up and writing the outputs, as a user waits for them)");
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_episode_and_step_counts_evaluate_prints() {
        let out = "table\n720 episodes, 41000 steps in 100.4 s (408 steps/s); results in x\n";
        assert_eq!(episodes_and_steps(out), Some((720, 41000)));
        assert_eq!(episodes_and_steps("nothing"), None);
    }
}
