//! Ranking: rows grouped by protocol and, within a protocol, by its version (the protocol
//! file's hash). Only rows of one version are ranked together; the version of the newest
//! row is current, any other is shown below it, marked older. Recovery protocols rank by
//! recovery rate, free drives by interventions per km (fewer first), route protocols by
//! driving score; every figure is shown with its interval.

use super::LeaderboardRow;

/// How the table is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Aligned text for a terminal.
    Text,
    /// A Markdown table per group (a README, a pull-request comment).
    Markdown,
}

fn est(v: Option<f64>, lo: Option<f64>, hi: Option<f64>, digits: usize) -> String {
    match (v, lo, hi) {
        (None, ..) => "-".into(),
        (Some(v), Some(lo), Some(hi)) => format!("{v:.digits$} [{lo:.digits$}, {hi:.digits$}]"),
        (Some(v), ..) => format!("{v:.digits$}"),
    }
}

/// The ranking key (higher ranks first) and what it is called.
fn key(kind: &str, r: &LeaderboardRow) -> f64 {
    match kind {
        "recovery" => r.recovery_rate,
        "free-drive" => r.interventions_per_km.map(|x| -x),
        _ => r.driving_score,
    }
    .unwrap_or(f64::NEG_INFINITY)
}

fn columns(kind: &str) -> [&'static str; 3] {
    match kind {
        "recovery" => ["recovery rate", "route completion", "collisions/km"],
        "free-drive" => ["interventions/km", "collisions/km", "off-road/km"],
        _ => ["driving score", "route completion", "collisions/km"],
    }
}

fn cells(kind: &str, r: &LeaderboardRow) -> [String; 3] {
    let rc = est(
        r.route_completion,
        r.route_completion_lo,
        r.route_completion_hi,
        3,
    );
    let coll = est(
        r.collisions_per_km,
        r.collisions_per_km_lo,
        r.collisions_per_km_hi,
        2,
    );
    match kind {
        "recovery" => [
            est(r.recovery_rate, r.recovery_rate_lo, r.recovery_rate_hi, 3),
            rc,
            coll,
        ],
        "free-drive" => [
            est(
                r.interventions_per_km,
                r.interventions_per_km_lo,
                r.interventions_per_km_hi,
                2,
            ),
            coll,
            est(
                r.off_road_events_per_km,
                r.off_road_events_per_km_lo,
                r.off_road_events_per_km_hi,
                2,
            ),
        ],
        _ => [
            est(r.driving_score, r.driving_score_lo, r.driving_score_hi, 3),
            rc,
            coll,
        ],
    }
}

/// A ranked row's cells: rank, policy, engine, episodes, clusters, the kind's three
/// figures, suite version, created.
fn line(k: usize, kind: &str, r: &LeaderboardRow) -> Vec<String> {
    let [a, b, c] = cells(kind, r);
    vec![
        (k + 1).to_string(),
        r.policy.clone(),
        r.engine.clone(),
        r.episodes.to_string(),
        r.clusters.to_string(),
        a,
        b,
        c,
        r.suite_version.clone(),
        r.created_utc.clone(),
    ]
}

/// The ranked table of `rows`.
pub fn ranked(rows: &[LeaderboardRow], format: Format) -> String {
    let mut protocols: Vec<&str> = rows.iter().map(|r| r.protocol.as_str()).collect();
    protocols.sort();
    protocols.dedup();
    let mut s = String::new();
    for p in protocols {
        let of_p: Vec<&LeaderboardRow> = rows.iter().filter(|r| r.protocol == p).collect();
        // Versions, newest first (by their newest row).
        let mut versions: Vec<(&str, &str)> = Vec::new();
        for r in &of_p {
            match versions.iter_mut().find(|(v, _)| *v == r.protocol_sha256) {
                Some((_, newest)) => *newest = (*newest).max(r.created_utc.as_str()),
                None => versions.push((&r.protocol_sha256, &r.created_utc)),
            }
        }
        versions.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        for (i, (version, _)) in versions.iter().enumerate() {
            let mut group: Vec<&LeaderboardRow> = of_p
                .iter()
                .copied()
                .filter(|r| r.protocol_sha256 == *version)
                .collect();
            let kind = group
                .iter()
                .map(|r| r.kind.as_str())
                .find(|k| !k.is_empty())
                .unwrap_or(if group.iter().any(|r| r.recovery_rate.is_some()) {
                    "recovery"
                } else {
                    "routes"
                });
            group.sort_by(|a, b| {
                key(kind, b)
                    .total_cmp(&key(kind, a))
                    .then(a.created_utc.cmp(&b.created_utc))
            });
            let short: String = version.chars().take(12).collect();
            let state = if i == 0 {
                "current".to_string()
            } else {
                "older version: not comparable with the current one".to_string()
            };
            s.push_str(&group_table(p, &short, &state, kind, &group, format));
        }
    }
    s
}

/// One protocol version's rows (`group`, ranked) as a text or Markdown table.
fn group_table(
    p: &str,
    short: &str,
    state: &str,
    kind: &str,
    group: &[&LeaderboardRow],
    format: Format,
) -> String {
    let mut s = String::new();
    let cols = columns(kind);
    match format {
        Format::Text => {
            s.push_str(&format!(
                "{p}, protocol {short} ({state}; ranked by {})\n",
                cols[0]
            ));
            s.push_str(&format!(
                "  {:<4} {:<16} {:<11} {:>5} {:>5}  {:<24} {:<24} {:<22} {:<8} created\n",
                "rank", "policy", "engine", "eps", "clus", cols[0], cols[1], cols[2], "suite"
            ));
            for (k, r) in group.iter().enumerate() {
                let c = line(k, kind, r);
                s.push_str(&format!(
                    "  {:<4} {:<16} {:<11} {:>5} {:>5}  {:<24} {:<24} {:<22} {:<8} {}\n",
                    c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9]
                ));
            }
        }
        Format::Markdown => {
            s.push_str(&format!(
                "### {p} — protocol `{short}` ({state}; ranked by {})\n\n",
                cols[0]
            ));
            s.push_str(&format!(
                "| rank | policy | engine | episodes | clusters | {} | {} | {} | suite | created |\n|---:|---|---|---:|---:|---|---|---|---|---|\n",
                cols[0], cols[1], cols[2]
            ));
            for (k, r) in group.iter().enumerate() {
                let mut c = line(k, kind, r);
                c[1] = c[1].replace('|', "\\|");
                s.push_str(&format!("| {} |\n", c.join(" | ")));
            }
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(policy: &str, sha: &str, created: &str, rate: f64) -> LeaderboardRow {
        LeaderboardRow {
            protocol: "recovery".into(),
            protocol_sha256: sha.into(),
            kind: "recovery".into(),
            policy: policy.into(),
            created_utc: created.into(),
            recovery_rate: Some(rate),
            recovery_rate_lo: Some(rate - 0.05),
            recovery_rate_hi: Some(rate + 0.05),
            ..LeaderboardRow::default()
        }
    }

    #[test]
    fn only_rows_of_one_protocol_version_are_ranked_together() {
        let rows = [
            row("old-best", "aaaa", "2026-01-01T00:00:00Z", 0.99),
            row("b", "bbbb", "2026-02-01T00:00:00Z", 0.80),
            row("a", "bbbb", "2026-02-02T00:00:00Z", 0.90),
        ];
        let t = ranked(&rows, Format::Text);
        let current = t.find("protocol bbbb (current").unwrap();
        let older = t.find("protocol aaaa (older version").unwrap();
        assert!(current < older, "{t}");
        let (a, b) = (t.find("  1    a ").unwrap(), t.find("  2    b ").unwrap());
        assert!(current < a && a < b && b < older, "a ranks above b: {t}");
        assert!(t.contains("0.900 [0.850, 0.950]"), "intervals shown: {t}");
        assert!(t[older..].contains("  1    old-best"), "{t}");
        let md = ranked(&rows, Format::Markdown);
        assert!(md.contains("### recovery — protocol `bbbb` (current; ranked by recovery rate)"));
        assert!(md.contains("| 1 | a | "), "{md}");
    }
}
