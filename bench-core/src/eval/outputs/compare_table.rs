//! The paired comparison of two runs ([`crate::eval::statistics::compare`]) as text for a
//! terminal or Markdown for a pull request: what `roadtest compare` prints.

use std::path::Path;

use crate::eval::run::rundir::RunIdentity;
use crate::eval::statistics::compare::{Comparison, MetricComparison};

/// The first 12 hex digits of a hash, as the tables show it.
pub fn short(sha: &str) -> String {
    sha.chars().take(12).collect()
}

/// What was compared: the protocol, the matched episodes and clusters, each run's policy
/// and folder, and any difference between the runs besides the policy.
pub fn header(runs: [(&RunIdentity, &Path); 2], c: &Comparison, md: bool) -> String {
    let [(a, a_dir), (b, b_dir)] = runs;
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
            a_dir.display()
        ),
        format!(
            "B: {} ({}) in {}",
            b.policy_name,
            short(&b.policy_sha256),
            b_dir.display()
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

/// A row per metric of `ms`, the first column headed `first`.
pub fn table(ms: &[MetricComparison], first: &str, md: bool) -> String {
    let rows: Vec<[String; 7]> = ms.iter().map(|m| row(m.metric, m)).collect();
    render(first, &rows, md)
}

/// The headline metric per condition (`names`, one per entry of `ms`).
pub fn condition_table(metric: &str, names: &[&str], ms: &[MetricComparison], md: bool) -> String {
    let rows: Vec<[String; 7]> = names.iter().zip(ms).map(|(n, m)| row(n, m)).collect();
    let title = format!("{metric} by condition");
    render(&title, &rows, md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recovery() -> MetricComparison {
        MetricComparison {
            metric: "recovery_rate",
            higher_is_better: true,
            a: 0.931,
            b: 0.997,
            diff: 0.0667,
            diff_lo: 0.0667,
            diff_hi: 0.0667,
            mcnemar_p: Some(7.1e-15),
            p_improvement: Some(0.533),
            detectable: 0.0,
        }
    }

    #[test]
    fn a_row_reads_as_the_terminal_and_markdown_show_it() {
        let text = table(&[recovery()], "metric", false);
        assert!(
            text.contains("recovery_rate     0.931    0.997  +0.067 [+0.067, +0.067]         7.1e-15     0.533      ±0.000"),
            "{text}"
        );
        let md = table(&[recovery()], "metric", true);
        assert!(md.starts_with(
            "| metric | A | B | B - A [95 % CI] | McNemar p | P(B > A) | detectable |\n|---|"
        ));
        assert!(md.contains("| recovery_rate | 0.931 | 0.997 | +0.067 [+0.067, +0.067] | 7.1e-15 | 0.533 | ±0.000 |"), "{md}");
        assert_eq!(short("80e2fa830067b466727a"), "80e2fa830067");
    }
}
