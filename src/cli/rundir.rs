//! A run directory on disk: `run.toml` (provenance), `episodes/` (one file per finished
//! episode, written atomically: what `--resume` and `merge` read), and the outputs
//! (`episodes.csv`, `summary.csv`, `recovery.csv`, `recovery.png`, `recovery.svg`)
//! written from the episode files, so single, resumed and merged runs write the same bytes.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use bench_core::eval::{self, Aggregate, EPISODE_COLUMNS, EpisodeRecord, Protocol};
use bench_core::fsutil::write_atomic;
use bench_core::viz;

use super::BadInput;

pub const EPISODES_DIR: &str = "episodes";

/// What identifies a run: a resumed or merged run must agree on all of it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunIdentity {
    pub protocol_name: String,
    pub protocol_file: String,
    pub protocol_sha256: String,
    pub policy_name: String,
    pub policy_sha256: String,
    pub engine: String,
    pub episodes_total: usize,
}

/// Provenance written to `run.toml`.
pub struct Provenance<'a> {
    pub id: &'a RunIdentity,
    pub shard: (usize, usize),
    pub episodes_in_shard: usize,
    pub jobs: usize,
    pub seeds: &'a [u64],
    pub towns: &'a [String],
    pub policy_spec: &'a str,
}

fn q(s: &str) -> String {
    // TOML basic strings share Rust's escapes for what we write (quotes, backslashes).
    format!("{s:?}")
}

pub fn git_revision() -> String {
    let dir = env!("CARGO_MANIFEST_DIR");
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(dir)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match run(&["rev-parse", "HEAD"]) {
        Some(rev) => {
            // Outputs under results/ do not make the code dirty.
            let dirty = run(&[
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                ":(exclude)results",
            ])
            .is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        None => "unknown".into(),
    }
}

fn host() -> String {
    std::fs::read_to_string("/etc/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Now as an RFC 3339 UTC timestamp (civil-from-days, Howard Hinnant's algorithm).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

pub fn write_run_toml(dir: &Path, p: &Provenance) -> Result<()> {
    let id = p.id;
    let seeds: Vec<String> = p.seeds.iter().map(|s| s.to_string()).collect();
    let towns: Vec<String> = p.towns.iter().map(|t| q(t)).collect();
    let text = format!(
        "# Provenance of this run (written by roadtest evaluate).\n[run]\nsuite_version = {}\ngit_revision = {}\ncreated_utc = {}\nhost = {}\njobs = {}\nshard = {}\nepisodes_in_shard = {}\n\n[protocol]\nname = {}\nfile = {}\nsha256 = {}\nepisodes_total = {}\nseeds = [{}]\ntowns = [{}]\nobservation_contract = \"roadtest.obs.v1\"\n\n[policy]\nname = {}\nspec = {}\nsha256 = {}\nengine = {}\n",
        q(env!("CARGO_PKG_VERSION")),
        q(&git_revision()),
        q(&utc_now()),
        q(&host()),
        p.jobs,
        q(&format!("{}/{}", p.shard.0, p.shard.1)),
        p.episodes_in_shard,
        q(&id.protocol_name),
        q(&id.protocol_file),
        q(&id.protocol_sha256),
        id.episodes_total,
        seeds.join(", "),
        towns.join(", "),
        q(&id.policy_name),
        q(p.policy_spec),
        q(&id.policy_sha256),
        q(&id.engine),
    );
    let path = dir.join("run.toml");
    write_atomic(&path, text.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// The identity and shard recorded in a run directory's `run.toml`.
pub fn read_run_toml(dir: &Path) -> Result<(RunIdentity, String)> {
    let path = dir.join("run.toml");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| BadInput(format!("{}: cannot read: {e}", path.display())))?;
    let t: toml::Table = text
        .parse()
        .map_err(|e| BadInput(format!("{}: not a run file: {e}", path.display())))?;
    let get = |table: &str, key: &str| -> Result<String> {
        let v = t
            .get(table)
            .and_then(|s| s.get(key))
            .ok_or_else(|| BadInput(format!("{}: missing {table}.{key}", path.display())))?;
        Ok(match v {
            toml::Value::String(s) => s.clone(),
            toml::Value::Integer(i) => i.to_string(),
            toml::Value::Float(f) => f.to_string(),
            toml::Value::Boolean(b) => b.to_string(),
            _ => bail!(BadInput(format!(
                "{}: {table}.{key} is not a scalar",
                path.display()
            ))),
        })
    };
    let total: usize = get("protocol", "episodes_total")?.parse().map_err(|_| {
        BadInput(format!(
            "{}: protocol.episodes_total is not a count",
            path.display()
        ))
    })?;
    Ok((
        RunIdentity {
            protocol_name: get("protocol", "name")?,
            protocol_file: get("protocol", "file")?,
            protocol_sha256: get("protocol", "sha256")?,
            policy_name: get("policy", "name")?,
            policy_sha256: get("policy", "sha256")?,
            engine: get("policy", "engine")?,
            episodes_total: total,
        },
        get("run", "shard")?,
    ))
}

pub fn episode_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(EPISODES_DIR).join(format!("{index:06}.csv"))
}

pub fn write_episode(dir: &Path, rec: &EpisodeRecord) -> std::io::Result<()> {
    let text = format!("{}\n{}\n", EPISODE_COLUMNS.join(","), rec.to_csv_row());
    write_atomic(&episode_path(dir, rec.index), text.as_bytes())
}

/// Every finished episode in `dir/episodes/` (temporary files of an interrupted write
/// are ignored).
pub fn read_episodes(dir: &Path) -> Result<Vec<EpisodeRecord>> {
    let ep_dir = dir.join(EPISODES_DIR);
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(&ep_dir) else {
        return Ok(out);
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "csv")
                && !p
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    paths.sort();
    for p in paths {
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("{}: cannot read", p.display()))?;
        let recs = eval::parse_episodes_csv(&text, &p.display().to_string()).map_err(BadInput)?;
        out.extend(recs);
    }
    Ok(out)
}

/// Write the aggregated outputs of `records` into `dir`; returns the overall aggregate.
pub fn write_outputs(
    dir: &Path,
    protocol: &Protocol,
    records: &[EpisodeRecord],
) -> Result<Aggregate> {
    let mut seen = std::collections::BTreeSet::new();
    for r in records {
        if !seen.insert(r.index) {
            bail!(BadInput(format!("episode {} appears twice", r.index)));
        }
    }
    let w = |name: &str, bytes: &[u8]| -> Result<()> {
        let path = dir.join(name);
        write_atomic(&path, bytes).with_context(|| format!("{}: cannot write", path.display()))
    };
    w("episodes.csv", eval::episodes_csv(records).as_bytes())?;
    w(
        "summary.csv",
        eval::summary_csv(&protocol.protocol.name, records).as_bytes(),
    )?;
    if protocol.recovery.is_some() {
        let cells = eval::recovery_cells(records);
        w("recovery.csv", eval::recovery_csv(&cells).as_bytes())?;
        let title = format!(
            "{}: recovery rate by offset ({} trials)",
            protocol.protocol.name,
            records.len()
        );
        w(
            "recovery.svg",
            eval::recovery_svg(&title, &cells).as_bytes(),
        )?;
        let (dys, dpsis) = eval::report::axes(&cells);
        let mut values = vec![f64::NAN; dys.len() * dpsis.len()];
        for c in &cells {
            let i = dys.iter().position(|d| *d == c.dy_m).expect("axis");
            let j = dpsis.iter().position(|d| *d == c.dpsi_deg).expect("axis");
            values[j * dys.len() + i] = c.rate.value;
        }
        let png = viz::heatmap_png(dys.len(), dpsis.len(), &values, &eval::report::rate_rgb)?;
        w("recovery.png", &png)?;
    }
    let all: Vec<&EpisodeRecord> = records.iter().collect();
    Ok(Aggregate::of(&all))
}
