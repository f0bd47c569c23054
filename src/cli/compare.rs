//! `roadtest compare RUN_A RUN_B`: is policy B better than A on the same episodes? The
//! analysis is bench-core's (`eval::compare`); this reads the runs, refuses a pair that
//! did not run the same protocol, prints the tables and sets the exit code.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};
use bench_core::eval::outputs::leaderboard::Format;
use bench_core::eval::statistics::compare::{self, Comparison, MetricComparison};
use bench_core::eval::{RunIdentity, parse_episodes_csv, run::rundir};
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
    after_help = "B - A for every metric, with a paired cluster-bootstrap 95 % interval (the same routes or base points drawn for both runs), the exact McNemar test for completed/recovered, P(B > A) and the smallest difference this run size detects (80 % power).\n\nExamples:\n  roadtest compare results/recovery-bundled-v1 results/recovery-bundled\n  roadtest compare baseline/ runs/pr/ --max-regression recovery_rate=0.02 --format md > comment.md"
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

fn load(dir: &Path) -> Result<(RunIdentity, Vec<bench_core::eval::EpisodeRecord>)> {
    let (id, _) = rundir::read_run_toml(dir)?;
    let path = dir.join("episodes.csv");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{}: cannot read it (a run writes episodes.csv when it finishes: finish it with evaluate --resume, or merge its shards)",
            path.display()
        )
    })?;
    let records = parse_episodes_csv(&text, &path.display().to_string())?;
    Ok((id, records))
}

pub fn run(args: CompareArgs) -> Result<ExitCode> {
    let (ida, ra) = load(&args.run_a)?;
    let (idb, rb) = load(&args.run_b)?;
    if ida.protocol_sha256 != idb.protocol_sha256 || ida.maps != idb.maps {
        bail!(BadInput(format!(
            "{} ran protocol {} ({}), {} ran {} ({}): only runs of the same protocol file and maps compare",
            args.run_a.display(),
            ida.protocol_name,
            short(&ida.protocol_sha256),
            args.run_b.display(),
            idb.protocol_name,
            short(&idb.protocol_sha256)
        )));
    }
    let c = compare::compare(&ra, &rb).map_err(|e| BadInput(e.to_string()))?;
    let md = matches!(args.format, FormatArg::Md);
    print!("{}", header(&args, &ida, &idb, &c, md));
    print!("{}", table(&c.overall, "metric", md));
    if !c.by_condition.is_empty() {
        let head = c.by_condition[0].1.metric;
        println!();
        let rows: Vec<MetricComparison> = c.by_condition.iter().map(|(_, m)| m.clone()).collect();
        let names: Vec<&str> = c.by_condition.iter().map(|(n, _)| n.as_str()).collect();
        print!("{}", condition_table(head, &names, &rows, md));
    }
    let mut failed = false;
    for (metric, delta) in &args.max_regression {
        let Some(m) = c.overall.iter().find(|m| m.metric == metric) else {
            bail!(BadInput(format!(
                "--max-regression {metric}: these runs have no {metric} to compare"
            )));
        };
        let regress = m.regresses(*delta);
        failed |= regress;
        let (bound, side) = if m.higher_is_better {
            (m.diff_lo, format!(">= -{delta}"))
        } else {
            (m.diff_hi, format!("<= {delta}"))
        };
        eprintln!(
            "max-regression {metric}: B - A = {:+.4}, interval bound {bound:+.4} must be {side}: {}",
            m.diff,
            if regress {
                "REGRESSION (not shown non-inferior)"
            } else {
                "ok"
            }
        );
    }
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn short(sha: &str) -> String {
    sha.chars().take(12).collect()
}

fn header(
    args: &CompareArgs,
    a: &RunIdentity,
    b: &RunIdentity,
    c: &Comparison,
    md: bool,
) -> String {
    let mut notes = Vec::new();
    for (what, x, y) in [
        ("engine", &a.engine, &b.engine),
        ("vehicle", &a.vehicle_sha256, &b.vehicle_sha256),
        ("contract", &a.contract, &b.contract),
        ("suite version", &a.suite_version, &b.suite_version),
    ] {
        if x != y {
            notes.push(format!("note: the runs differ in {what} ({x} vs {y})"));
        }
    }
    let lines = [
        format!(
            "{} (protocol {}): {} matched episodes in {} clusters; 95 % paired cluster-bootstrap intervals",
            a.protocol_name,
            short(&a.protocol_sha256),
            c.episodes,
            c.clusters
        ),
        format!(
            "A: {} ({}) in {}",
            a.policy_name,
            short(&a.policy_sha256),
            args.run_a.display()
        ),
        format!(
            "B: {} ({}) in {}",
            b.policy_name,
            short(&b.policy_sha256),
            args.run_b.display()
        ),
    ];
    let mut s = String::new();
    for l in lines.iter().chain(&notes) {
        s.push_str(l);
        s.push_str(if md { "  \n" } else { "\n" });
    }
    s.push('\n');
    s
}

fn num(v: f64) -> String {
    if v.is_infinite() {
        "inf".into()
    } else {
        format!("{v:.3}")
    }
}

fn diff(m: &MetricComparison) -> String {
    format!("{:+.3} [{:+.3}, {:+.3}]", m.diff, m.diff_lo, m.diff_hi)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

fn row(label: &str, m: &MetricComparison) -> [String; 7] {
    [
        label.to_string(),
        num(m.a),
        num(m.b),
        diff(m),
        m.mcnemar_p.map_or("-".into(), |p| {
            if p < 1e-4 {
                format!("{p:.1e}")
            } else {
                format!("{p:.4}")
            }
        }),
        opt(m.p_improvement, 3),
        format!("±{:.3}", m.detectable),
    ]
}

const HEAD: [&str; 6] = [
    "A",
    "B",
    "B - A [95 % CI]",
    "McNemar p",
    "P(B > A)",
    "detectable",
];

fn render(first: &str, rows: &[[String; 7]], md: bool) -> String {
    let mut s = String::new();
    if md {
        s.push_str(&format!("| {first} | {} |\n", HEAD.join(" | ")));
        s.push_str("|---|---:|---:|---|---:|---:|---:|\n");
        for r in rows {
            s.push_str(&format!("| {} |\n", r.join(" | ")));
        }
    } else {
        let w0 = rows
            .iter()
            .map(|r| r[0].len())
            .max()
            .unwrap_or(0)
            .max(first.len());
        s.push_str(&format!(
            "{first:<w0$}  {:>8} {:>8}  {:<28} {:>10} {:>9} {:>11}\n",
            HEAD[0], HEAD[1], HEAD[2], HEAD[3], HEAD[4], HEAD[5]
        ));
        for r in rows {
            s.push_str(&format!(
                "{:<w0$}  {:>8} {:>8}  {:<28} {:>10} {:>9} {:>11}\n",
                r[0], r[1], r[2], r[3], r[4], r[5], r[6]
            ));
        }
    }
    s
}

fn table(ms: &[MetricComparison], first: &str, md: bool) -> String {
    let rows: Vec<[String; 7]> = ms.iter().map(|m| row(m.metric, m)).collect();
    render(first, &rows, md)
}

fn condition_table(metric: &str, names: &[&str], ms: &[MetricComparison], md: bool) -> String {
    let rows: Vec<[String; 7]> = names.iter().zip(ms).map(|(n, m)| row(n, m)).collect();
    let title = format!("{metric} by condition");
    render(&title, &rows, md)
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
