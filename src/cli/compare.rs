//! `roadtest compare RUN_A RUN_B`: is policy B better than A on the same episodes? The
//! analysis is bench-core's (`eval::compare`); this reads the runs, refuses a pair that
//! did not run the same protocol, prints the tables and sets the exit code.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use bench_core::eval::RunIdentity;
use bench_core::eval::outputs::compare_table;
use bench_core::eval::outputs::leaderboard::Format;
use bench_core::eval::run::rundir;
use bench_core::eval::statistics::compare::{self, Comparison, MetricComparison};
use clap::Args;

use super::BadInput;

/// `--format`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum FormatArg {
    /// Aligned text for a terminal.
    Text,
    /// Markdown (a pull-request comment, a README).
    Md,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Text => Format::Text,
            FormatArg::Md => Format::Markdown,
        }
    }
}

#[derive(Args)]
#[command(
    after_help = "B - A for every metric, with a paired cluster-bootstrap 95 % interval (the same routes or base points drawn for both runs), the exact McNemar test for completed/recovered, P(B > A) and the smallest difference this run size detects (80 % power).\n\nExamples:\n  roadtest compare results/recovery-bundled-v1 results/recovery-bundled\n  roadtest compare baseline/ runs/pr/ --max-regression recovery_rate=0.02 --format md > comment.md\n  roadtest compare baseline/ runs/pr/ --report pr.html"
)]
pub struct CompareArgs {
    /// The baseline run directory (A).
    run_a: PathBuf,
    /// The candidate run directory (B), of the same protocol.
    run_b: PathBuf,
    /// Exit 1 unless B is shown non-inferior: the interval of B - A must exclude a
    /// regression worse than DELTA (repeatable), e.g. recovery_rate=0.02 or
    /// collisions_per_km=0.05 (for a lower-is-better metric, an increase).
    #[arg(long, value_parser = parse_regression)]
    max_regression: Vec<(String, f64)>,
    /// text or md.
    #[arg(long, value_enum, default_value = "text")]
    format: FormatArg,
    /// Also write this HTML page (as `roadtest report A B`): the paired tables and the
    /// first episodes whose success differs, filmed side by side.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
}

fn parse_regression(s: &str) -> Result<(String, f64), String> {
    let (k, v) = s.split_once('=').ok_or_else(|| {
        format!("--max-regression {s:?}: expected METRIC=DELTA, e.g. recovery_rate=0.02")
    })?;
    let k = k.trim();
    if bench_core::eval::statistics::summary::metric(k).is_none() {
        return Err(format!(
            "--max-regression {s:?}: unknown metric {k:?}: expected one of {}",
            bench_core::eval::statistics::summary::metric_names()
        ));
    }
    let delta: f64 = v
        .trim()
        .parse()
        .ok()
        .filter(|d: &f64| d.is_finite() && *d >= 0.0)
        .ok_or_else(|| format!("--max-regression {s:?}: {v:?} is not a number >= 0"))?;
    Ok((k.to_string(), delta))
}

/// Two runs of one protocol file on the same maps, read and compared; refused otherwise.
fn paired(
    run_a: &std::path::Path,
    run_b: &std::path::Path,
) -> Result<(RunIdentity, RunIdentity, Comparison)> {
    let (ida, ra) = rundir::read_finished(run_a)?;
    let (idb, rb) = rundir::read_finished(run_b)?;
    let other_maps: Vec<String> = ida
        .differences(&idb)
        .into_iter()
        .filter(|d| d.starts_with("map ") || d.starts_with("towns"))
        .collect();
    if ida.protocol_sha256 == idb.protocol_sha256 && !other_maps.is_empty() {
        bail!(BadInput(format!(
            "{} and {} ran protocol {} on other maps ({}): only runs of the same protocol file and maps compare",
            run_a.display(),
            run_b.display(),
            ida.protocol_name,
            other_maps.join(", ")
        )));
    }
    if ida.protocol_sha256 != idb.protocol_sha256 {
        bail!(BadInput(format!(
            "{} ran protocol {} ({}), {} ran {} ({}): only runs of the same protocol file and maps compare",
            run_a.display(),
            ida.protocol_name,
            compare_table::short(&ida.protocol_sha256),
            run_b.display(),
            idb.protocol_name,
            compare_table::short(&idb.protocol_sha256)
        )));
    }
    let c = compare::compare(&ra, &rb).map_err(|e| BadInput(e.to_string()))?;
    Ok((ida, idb, c))
}

/// What `compare` prints: the header, the overall table and the per-condition one.
fn render(runs: [(&RunIdentity, &std::path::Path); 2], c: &Comparison, md: bool) -> String {
    let mut s = compare_table::header(runs, c, md);
    s.push_str(&compare_table::table(&c.overall, "metric", md));
    if !c.by_condition.is_empty() {
        let head = c.by_condition[0].1.metric;
        s.push('\n');
        let rows: Vec<MetricComparison> = c.by_condition.iter().map(|(_, m)| m.clone()).collect();
        let names: Vec<&str> = c.by_condition.iter().map(|(n, _)| n.as_str()).collect();
        s.push_str(&compare_table::condition_table(head, &names, &rows, md));
    }
    s
}

/// `compare A B --format md`'s tables, for the report of two runs.
pub(super) fn tables(run_a: &std::path::Path, run_b: &std::path::Path) -> Result<String> {
    let (ida, idb, c) = paired(run_a, run_b)?;
    Ok(render([(&ida, run_a), (&idb, run_b)], &c, true))
}

pub fn run(ctx: &super::Context, args: CompareArgs) -> Result<ExitCode> {
    let (ida, idb, c) = paired(&args.run_a, &args.run_b)?;
    let md = matches!(args.format, FormatArg::Md);
    print!(
        "{}",
        render([(&ida, &args.run_a), (&idb, &args.run_b)], &c, md)
    );
    if let Some(page) = &args.report {
        let runs = [args.run_a.clone(), args.run_b.clone()];
        super::report::write(ctx, &runs, page, 10, None, &Default::default())?;
        eprintln!("report: {}", page.display());
    }
    let mut failed = false;
    for (metric, delta) in &args.max_regression {
        let Some(m) = c.overall.iter().find(|m| m.metric == metric) else {
            bail!(BadInput(format!(
                "--max-regression {metric}: these runs have no {metric} to compare"
            )));
        };
        let verdict = m.max_regression(*delta);
        eprintln!("{}", verdict.line);
        failed |= !verdict.passed;
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regression_limits_parse_and_bad_ones_name_themselves() {
        assert_eq!(
            parse_regression("recovery_rate=0.02").unwrap(),
            ("recovery_rate".into(), 0.02)
        );
        for bad in [
            "recovery_rate",
            "speed=1",
            "recovery_rate=-1",
            "recovery_rate=nan",
        ] {
            let e = parse_regression(bad).unwrap_err();
            assert!(e.contains(&format!("{bad:?}")), "{bad}: {e}");
        }
    }
}
