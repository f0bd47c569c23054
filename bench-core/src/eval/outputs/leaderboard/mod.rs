//! The leaderboard CSV: one row per evaluated run (`evaluate --leaderboard FILE`), read
//! back and ranked per protocol version ([`ranked`]). Rows are serde records through the
//! `csv` crate; a file that does not parse is refused, never rewritten.

mod rank;

pub use rank::{Format, ranked};

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::eval::run::rundir::{RunError, RunIdentity, io, write_file};
use crate::eval::statistics::summary::Aggregate;

/// One run on the leaderboard: what ran (suite, protocol and policy by hash, engine), its
/// headline metrics with their 95 % intervals, and where its files are. Rows of
/// different protocol hashes are never ranked together.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LeaderboardRow {
    /// roadtest's version.
    pub suite_version: String,
    /// The protocol's name.
    pub protocol: String,
    /// SHA-256 of the protocol file: its version.
    pub protocol_sha256: String,
    /// `routes`, `recovery` or `free-drive` (decides the ranking).
    pub kind: String,
    /// The policy's name.
    pub policy: String,
    /// SHA-256 of the policy's files.
    pub policy_sha256: String,
    /// The engine that ran it.
    pub engine: String,
    /// Episodes in the run.
    pub episodes: usize,
    /// Clusters (independent routes, base points or starts) the intervals resample.
    pub clusters: usize,
    /// km driven.
    #[serde(with = "opt6")]
    pub km: Option<f64>,
    /// Route completion (CARLA's: before the first intervention).
    #[serde(with = "opt6")]
    pub route_completion: Option<f64>,
    /// Its interval's lower end.
    #[serde(with = "opt6")]
    pub route_completion_lo: Option<f64>,
    /// Its interval's upper end.
    #[serde(with = "opt6")]
    pub route_completion_hi: Option<f64>,
    /// Driving score (CARLA's).
    #[serde(with = "opt6")]
    pub driving_score: Option<f64>,
    /// Its interval's lower end.
    #[serde(with = "opt6")]
    pub driving_score_lo: Option<f64>,
    /// Its interval's upper end.
    #[serde(with = "opt6")]
    pub driving_score_hi: Option<f64>,
    /// Collisions per km.
    #[serde(with = "opt6")]
    pub collisions_per_km: Option<f64>,
    /// Its interval's lower end.
    #[serde(with = "opt6")]
    pub collisions_per_km_lo: Option<f64>,
    /// Its interval's upper end.
    #[serde(with = "opt6")]
    pub collisions_per_km_hi: Option<f64>,
    /// Off-road events per km.
    #[serde(with = "opt6")]
    pub off_road_events_per_km: Option<f64>,
    /// Its interval's lower end.
    #[serde(with = "opt6")]
    pub off_road_events_per_km_lo: Option<f64>,
    /// Its interval's upper end.
    #[serde(with = "opt6")]
    pub off_road_events_per_km_hi: Option<f64>,
    /// Interventions per km.
    #[serde(with = "opt6")]
    pub interventions_per_km: Option<f64>,
    /// Its interval's lower end.
    #[serde(with = "opt6")]
    pub interventions_per_km_lo: Option<f64>,
    /// Its interval's upper end.
    #[serde(with = "opt6")]
    pub interventions_per_km_hi: Option<f64>,
    /// Recovery rate (recovery protocols).
    #[serde(with = "opt6")]
    pub recovery_rate: Option<f64>,
    /// Its interval's lower end.
    #[serde(with = "opt6")]
    pub recovery_rate_lo: Option<f64>,
    /// Its interval's upper end.
    #[serde(with = "opt6")]
    pub recovery_rate_hi: Option<f64>,
    /// Episodes ended by a policy failure.
    pub policy_failures: usize,
    /// The program's source revision.
    pub git_revision: String,
    /// When the run was made.
    pub created_utc: String,
    /// Where the run's files are.
    pub run_dir: String,
}

/// Six fixed decimals, empty for a value that is not there (or not finite).
mod opt6 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&v.map(crate::eval::run::record::f6).unwrap_or_default())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        let text = String::deserialize(d)?;
        if text.is_empty() {
            return Ok(None);
        }
        // A non-finite figure is never written (it is left empty); one in a file was put
        // there by hand, and NaN would rank above every real figure.
        text.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Some)
            .ok_or_else(|| serde::de::Error::custom(format!("{text:?} is not a finite number")))
    }
}

impl LeaderboardRow {
    /// The row of a finished run of a protocol of `kind`, made at `created_utc`.
    pub fn new(
        id: &RunIdentity,
        kind: &str,
        overall: &Aggregate,
        git_revision: &str,
        created_utc: &str,
        run_dir: &Path,
    ) -> Self {
        let finite = |x: f64| Some(x).filter(|x| x.is_finite());
        let e = |name: &str| {
            let e = overall.estimate(name);
            (finite(e.value), finite(e.lo), finite(e.hi))
        };
        let (route_completion, route_completion_lo, route_completion_hi) = e("route_completion");
        let (driving_score, driving_score_lo, driving_score_hi) = e("driving_score");
        let (collisions_per_km, collisions_per_km_lo, collisions_per_km_hi) =
            e("collisions_per_km");
        let (off_road_events_per_km, off_road_events_per_km_lo, off_road_events_per_km_hi) =
            e("off_road_events_per_km");
        let (interventions_per_km, interventions_per_km_lo, interventions_per_km_hi) =
            e("interventions_per_km");
        let (recovery_rate, recovery_rate_lo, recovery_rate_hi) = e("recovery_rate");
        Self {
            suite_version: id.suite_version.clone(),
            protocol: id.protocol_name.clone(),
            protocol_sha256: id.protocol_sha256.clone(),
            kind: kind.to_string(),
            policy: id.policy_name.clone(),
            policy_sha256: id.policy_sha256.clone(),
            engine: id.engine.clone(),
            episodes: overall.episodes,
            clusters: overall.clusters,
            km: finite(overall.km),
            route_completion,
            route_completion_lo,
            route_completion_hi,
            driving_score,
            driving_score_lo,
            driving_score_hi,
            collisions_per_km,
            collisions_per_km_lo,
            collisions_per_km_hi,
            off_road_events_per_km,
            off_road_events_per_km_lo,
            off_road_events_per_km_hi,
            interventions_per_km,
            interventions_per_km_lo,
            interventions_per_km_hi,
            recovery_rate,
            recovery_rate_lo,
            recovery_rate_hi,
            policy_failures: overall.policy_failures,
            git_revision: git_revision.to_string(),
            created_utc: created_utc.to_string(),
            run_dir: run_dir.display().to_string(),
        }
    }
}

fn header() -> String {
    crate::eval::run::record::csv_header(LeaderboardRow::default())
}

/// Every row of leaderboard `path`; an error names the line that does not parse.
pub fn read(path: &Path) -> Result<Vec<LeaderboardRow>, RunError> {
    let shown = path.display().to_string();
    let bytes = crate::fsutil::read(path).map_err(io(path, "read"))?;
    parse(&bytes, &shown)
}

fn parse(bytes: &[u8], shown: &str) -> Result<Vec<LeaderboardRow>, RunError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| RunError::Invalid(format!("{shown}: not UTF-8 text ({e})")))?;
    if text.lines().next() != Some(header().as_str()) {
        return Err(RunError::Invalid(format!(
            "{shown}: not a leaderboard of this roadtest version (header differs; rows now carry protocol hashes and intervals): start a new file, or remake its rows with `roadtest rederive --leaderboard FILE RUN...` for runs under results/"
        )));
    }
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for row in reader.deserialize::<LeaderboardRow>() {
        let at = |e: &csv::Error| e.position().map_or(0, |p| p.line());
        let row = row.map_err(|e| {
            RunError::Invalid(format!(
                "{shown} line {}: {}",
                at(&e),
                crate::eval::run::record::csv_error_text(&e)
            ))
        })?;
        // Lines count from the header's 1; rows hold no line breaks (names are quoted).
        row.check()
            .map_err(|m| RunError::Invalid(format!("{shown} line {}: {m}", rows.len() + 2)))?;
        rows.push(row);
    }
    Ok(rows)
}

impl LeaderboardRow {
    /// What a row written by roadtest always satisfies: each interval holds its point,
    /// fractions in [0, 1], rates and km not negative, at most as many clusters and
    /// policy failures as episodes. A row edited by hand that breaks one is refused.
    fn check(&self) -> Result<(), String> {
        let triples = [
            (
                "route_completion",
                self.route_completion,
                self.route_completion_lo,
                self.route_completion_hi,
                true,
            ),
            (
                "driving_score",
                self.driving_score,
                self.driving_score_lo,
                self.driving_score_hi,
                true,
            ),
            (
                "collisions_per_km",
                self.collisions_per_km,
                self.collisions_per_km_lo,
                self.collisions_per_km_hi,
                false,
            ),
            (
                "off_road_events_per_km",
                self.off_road_events_per_km,
                self.off_road_events_per_km_lo,
                self.off_road_events_per_km_hi,
                false,
            ),
            (
                "interventions_per_km",
                self.interventions_per_km,
                self.interventions_per_km_lo,
                self.interventions_per_km_hi,
                false,
            ),
            (
                "recovery_rate",
                self.recovery_rate,
                self.recovery_rate_lo,
                self.recovery_rate_hi,
                true,
            ),
        ];
        // Six printed decimals: a point may sit half a unit of the last one outside.
        const SLACK: f64 = 1e-6;
        for (name, point, lo, hi, fraction) in triples {
            for (column, v) in [
                (name.to_string(), point),
                (format!("{name}_lo"), lo),
                (format!("{name}_hi"), hi),
            ] {
                if let Some(v) = v
                    && (v < 0.0 || (fraction && v > 1.0 + SLACK))
                {
                    let range = if fraction { "in [0, 1]" } else { "at least 0" };
                    return Err(format!("`{column}` is {v}; expected a number {range}"));
                }
            }
            if let (Some(p), Some(lo), Some(hi)) = (point, lo, hi)
                && !(lo <= p + SLACK && p <= hi + SLACK)
            {
                return Err(format!(
                    "`{name}` is {p} outside its interval [{lo}, {hi}] (`{name}_lo` <= `{name}` <= `{name}_hi` expected)"
                ));
            }
        }
        if let Some(km) = self.km.filter(|k| *k < 0.0) {
            return Err(format!("`km` is {km}; expected a number at least 0"));
        }
        for (column, n) in [
            ("clusters", self.clusters),
            ("policy_failures", self.policy_failures),
        ] {
            if n > self.episodes {
                return Err(format!(
                    "`{column}` is {n}, more than `episodes` ({})",
                    self.episodes
                ));
            }
        }
        Ok(())
    }
}

/// Append `row` to leaderboard `path` (created with its header if missing). A file that
/// does not parse is refused and left as it is. Writers on one machine take turns: an
/// exclusive lock on `PATH.lock` is held from reading the file to renaming its new text
/// into place, so concurrent runs appending to one leaderboard keep every row.
pub fn append(path: &Path, row: &LeaderboardRow) -> Result<(), RunError> {
    let lock_path = path.with_file_name(format!(
        "{}.lock",
        path.file_name()
            .map_or("leaderboard".into(), |n| n.to_string_lossy())
    ));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir, "create"))?;
    }
    let lock = crate::fsutil::lock_file(&lock_path).map_err(io(&lock_path, "create"))?;
    let result = append_locked(path, row);
    let _ = lock.unlock();
    result
}

fn append_locked(path: &Path, row: &LeaderboardRow) -> Result<(), RunError> {
    let mut bytes = match crate::fsutil::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(io(path, "read")(e)),
    };
    let mut w = csv::WriterBuilder::new()
        .has_headers(bytes.is_empty())
        .from_writer(Vec::new());
    if !bytes.is_empty() {
        parse(&bytes, &path.display().to_string())?;
        if !bytes.ends_with(b"\n") {
            bytes.push(b'\n');
        }
    }
    w.serialize(row).expect("a row serialises to memory");
    bytes.extend(w.into_inner().expect("in memory"));
    write_file(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_keeps_its_published_order_and_bad_files_are_refused() {
        assert_eq!(
            header(),
            "suite_version,protocol,protocol_sha256,kind,policy,policy_sha256,engine,episodes,clusters,km,route_completion,route_completion_lo,route_completion_hi,driving_score,driving_score_lo,driving_score_hi,collisions_per_km,collisions_per_km_lo,collisions_per_km_hi,off_road_events_per_km,off_road_events_per_km_lo,off_road_events_per_km_hi,interventions_per_km,interventions_per_km_lo,interventions_per_km_hi,recovery_rate,recovery_rate_lo,recovery_rate_hi,policy_failures,git_revision,created_utc,run_dir"
        );
        let good = format!(
            "{}\n0.1.0,p,cd,routes,x,ab,tract,3,3,1.000000,0.5,0.4,0.6,,,,,,,,,,,,,,,,0,r,t,d\n",
            header()
        );
        let rows = parse(good.as_bytes(), "lb.csv").unwrap();
        assert_eq!(rows[0].route_completion, Some(0.5));
        assert_eq!(rows[0].driving_score, None);
        let short = format!("{}\np,x\n", header());
        let e = parse(short.as_bytes(), "lb.csv").unwrap_err().to_string();
        assert!(e.contains("lb.csv line 2"), "{e}");
        let e = parse(b"\xff\xfe", "lb.csv").unwrap_err().to_string();
        assert!(e.contains("not UTF-8"), "{e}");
        // A NaN put in by hand would rank first: it is refused, naming the line.
        let nan = good.replace(",0.5,0.4,0.6,", ",NaN,0.4,0.6,");
        let e = parse(nan.as_bytes(), "lb.csv").unwrap_err().to_string();
        assert!(
            e.contains("lb.csv line 2") && e.contains("not a finite number"),
            "{e}"
        );
    }

    #[test]
    fn concurrent_appends_keep_every_row_and_a_missing_newline_is_mended() {
        let dir = std::env::temp_dir().join(format!("roadtest-lb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("lb.csv");
        let row = |i: usize| LeaderboardRow {
            protocol: "p".into(),
            policy: format!("policy-{i}"),
            episodes: i,
            km: Some(1.0),
            route_completion: Some(0.5),
            run_dir: "runs/a,b".into(),
            ..LeaderboardRow::default()
        };
        std::thread::scope(|s| {
            for i in 0..12 {
                let (path, row) = (&path, row(i));
                s.spawn(move || append(path, &row).unwrap());
            }
        });
        let rows = read(&path).unwrap();
        assert_eq!(rows.len(), 12, "no row lost");
        assert!(
            rows.iter().any(|r| r.run_dir == "runs/a,b"),
            "commas are quoted"
        );
        // A file whose last line lacks its newline gets the new row on a line of its own.
        let text = crate::fsutil::read_to_string(&path).unwrap();
        std::fs::write(&path, text.trim_end()).unwrap();
        append(&path, &row(99)).unwrap();
        assert_eq!(read(&path).unwrap().len(), 13);
        // A file that does not parse is refused and left as it was.
        std::fs::write(&path, b"garbage\n").unwrap();
        assert!(append(&path, &row(1)).is_err());
        assert_eq!(crate::fsutil::read(&path).unwrap(), b"garbage\n");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rows_that_contradict_themselves_are_refused_with_the_line() {
        let good = LeaderboardRow {
            episodes: 4,
            clusters: 2,
            km: Some(1.0),
            route_completion: Some(0.5),
            route_completion_lo: Some(0.4),
            route_completion_hi: Some(0.6),
            collisions_per_km: Some(1.0),
            ..LeaderboardRow::default()
        };
        let text = |r: &LeaderboardRow| {
            crate::eval::run::record::csv_text([good.clone(), r.clone()], LeaderboardRow::default())
        };
        assert_eq!(parse(text(&good).as_bytes(), "b.csv").unwrap().len(), 2);
        for (bad, says) in [
            (
                LeaderboardRow {
                    route_completion_lo: Some(0.55),
                    ..good.clone()
                },
                "outside its interval",
            ),
            (
                LeaderboardRow {
                    route_completion: Some(1.5),
                    route_completion_hi: Some(1.6),
                    ..good.clone()
                },
                "in [0, 1]",
            ),
            (
                LeaderboardRow {
                    collisions_per_km: Some(-1.0),
                    ..good.clone()
                },
                "`collisions_per_km` is -1",
            ),
            (
                LeaderboardRow {
                    km: Some(-2.0),
                    ..good.clone()
                },
                "`km`",
            ),
            (
                LeaderboardRow {
                    clusters: 5,
                    ..good.clone()
                },
                "`clusters` is 5",
            ),
            (
                LeaderboardRow {
                    policy_failures: 9,
                    ..good.clone()
                },
                "`policy_failures`",
            ),
        ] {
            let e = parse(text(&bad).as_bytes(), "b.csv")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("b.csv line 3") && e.contains(says),
                "{says}: {e}"
            );
        }
    }
}
