//! A run directory on disk: `run.toml` (provenance), `episodes/` (one file per finished
//! episode, written atomically: what a resumed run and a merge read), and the outputs
//! (`episodes.csv`, `summary.csv`, `recovery.csv` and the recovery charts, PNG and SVG)
//! written from the episode files, so single, resumed and merged runs write the same bytes.

use std::path::{Path, PathBuf};

use super::protocol::Protocol;
use super::record::{EpisodeRecord, RecordError, parse_episodes_csv};
use crate::eval::outputs::report::RunReport;

/// The folder of per-episode files inside a run directory.
pub const EPISODES_DIR: &str = "episodes";
/// The provenance file of a run directory.
pub const RUN_FILE: &str = "run.toml";

/// Why a run directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A file could not be read or written.
    #[error("{path}: cannot {action}: {source}")]
    Io {
        /// The file or folder.
        path: String,
        /// `read`, `write`, `create`.
        action: &'static str,
        /// The system's reason.
        source: std::io::Error,
    },
    /// What is on disk does not fit together (the user's input, exit code 2).
    #[error("{0}")]
    Invalid(String),
    /// An episode file is not one this version wrote.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] crate::fsutil::WriteError),
}

/// An I/O error of `path` as a [`RunError`] (for `map_err`).
pub(crate) fn io(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> RunError {
    let path = path.display().to_string();
    move |source| RunError::Io {
        path,
        action,
        source,
    }
}

/// The files a run directory holds (outputs written elsewhere must not be one of them).
pub fn own_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = [
        RUN_FILE,
        "episodes.csv",
        "summary.csv",
        "recovery.csv",
        ".lock",
    ]
    .iter()
    .map(|f| dir.join(f))
    .collect();
    for stem in ["recovery", "recovery_curve", "time_to_recover"] {
        for ext in ["svg", "png"] {
            files.push(dir.join(format!("{stem}.{ext}")));
        }
    }
    files.push(dir.join(EPISODES_DIR));
    files
}

/// Write `bytes` to `path` atomically, naming the file on failure.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    Ok(crate::fsutil::write(path, bytes)?)
}

/// What identifies a run: everything that shapes an episode's result. A resumed or merged
/// run must agree on all of it but the protocol file's path.
#[derive(Debug, Clone, PartialEq)]
pub struct RunIdentity {
    /// The suite's version.
    pub suite_version: String,
    /// The observation contract fed to the policy.
    pub contract: String,
    /// The protocol's name.
    pub protocol_name: String,
    /// The protocol file as given.
    pub protocol_file: String,
    /// SHA-256 of the protocol file's bytes.
    pub protocol_sha256: String,
    /// The policy's name.
    pub policy_name: String,
    /// SHA-256 of the policy's files.
    pub policy_sha256: String,
    /// The engine that ran it (`tract`, `onnxruntime`, `builtin`).
    pub engine: String,
    /// The kernels it ran with, what decides a network's last bits: `exact` (tract's
    /// baseline kernels, alike on every CPU of the architecture), `native ISA,...` (the
    /// instruction sets tract used), `onnxruntime` or `none` (no network). Empty in runs
    /// recorded before it.
    pub kernels: String,
    /// How the policy was degraded on purpose (`evaluate --degrade`, [`crate::episode::degrade`]);
    /// empty: as it is.
    pub degrade: String,
    /// SHA-256 of the vehicle spec.
    pub vehicle_sha256: String,
    /// Each town and the SHA-256 of its map file's bytes, in protocol order.
    pub maps: Vec<(String, String)>,
    /// Episodes in the whole protocol (all shards).
    pub episodes_total: usize,
    /// Whether the policy is told its route (`route`/`command` input, or privileged).
    pub knows_route: bool,
}

/// What a route protocol's numbers mean for a policy that is not told its route.
pub const ROUTE_BLIND_NOTE: &str = "the policy takes neither `route` nor `command`: on this route protocol its deviations measure how often it guesses the route's turns, not how well it drives";

/// The caveat a run of `protocol` by a policy that does (not) know its route carries.
pub fn route_note(protocol: &super::protocol::Protocol, knows_route: bool) -> Option<&'static str> {
    (protocol.design == super::protocol::Design::Routes && !knows_route).then_some(ROUTE_BLIND_NOTE)
}

impl RunIdentity {
    /// What differs between two identities, by name (the protocol file's path is not part
    /// of a run's identity: the same file may sit elsewhere on another machine).
    pub fn differences(&self, other: &Self) -> Vec<String> {
        let mut d = Vec::new();
        let mut check = |what: &str, a: &str, b: &str| {
            if a != b {
                d.push(format!("{what} ({a} vs {b})"));
            }
        };
        check("suite version", &self.suite_version, &other.suite_version);
        check("contract", &self.contract, &other.contract);
        check("protocol", &self.protocol_sha256, &other.protocol_sha256);
        check("policy", &self.policy_sha256, &other.policy_sha256);
        check("engine", &self.engine, &other.engine);
        let shown = |k: &str| {
            if k.is_empty() {
                "unrecorded".to_string()
            } else {
                k.to_string()
            }
        };
        check("kernels", &shown(&self.kernels), &shown(&other.kernels));
        let as_is = |d: &str| if d.is_empty() { "none" } else { d }.to_string();
        check("degrade", &as_is(&self.degrade), &as_is(&other.degrade));
        check("vehicle", &self.vehicle_sha256, &other.vehicle_sha256);
        // Compared by town name: run.toml keeps its maps table in name order.
        let sorted = |m: &[(String, String)]| {
            let mut m = m.to_vec();
            m.sort();
            m
        };
        let (mine, theirs) = (sorted(&self.maps), sorted(&other.maps));
        let names = |m: &[(String, String)]| m.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
        check(
            "towns",
            &names(&mine).join(", "),
            &names(&theirs).join(", "),
        );
        for ((town, a), (_, b)) in mine.iter().zip(&theirs) {
            check(&format!("map {town}"), a, b);
        }
        if self.episodes_total != other.episodes_total {
            d.push(format!(
                "episodes ({} vs {})",
                self.episodes_total, other.episodes_total
            ));
        }
        d
    }
}

/// Provenance written to `run.toml`.
pub struct Provenance<'a> {
    /// The run's identity.
    pub id: &'a RunIdentity,
    /// (i, N): this directory holds the i-th of N slices.
    pub shard: (usize, usize),
    /// Episodes in this slice.
    pub episodes_in_shard: usize,
    /// Worker threads.
    pub jobs: usize,
    /// The protocol's seeds.
    pub seeds: &'a [u64],
    /// The towns, in order.
    pub towns: &'a [String],
    /// The policy as the user named it.
    pub policy_spec: &'a str,
    /// The source revision of the program that ran (the caller knows it).
    pub git_revision: &'a str,
    /// A caveat on what the run's numbers mean ([`route_note`]), if any.
    pub note: Option<&'a str>,
}

fn q(s: &str) -> String {
    crate::fsutil::toml_string(s)
}

fn host() -> String {
    crate::fsutil::read_to_string("/etc/hostname")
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

/// Write `dir/run.toml`.
pub fn write_run_toml(dir: &Path, p: &Provenance) -> Result<(), RunError> {
    let id = p.id;
    let seeds: Vec<String> = p.seeds.iter().map(|s| s.to_string()).collect();
    let towns: Vec<String> = p.towns.iter().map(|t| q(t)).collect();
    let maps: Vec<String> = id
        .maps
        .iter()
        .map(|(t, sha)| format!("{} = {}", q(t), q(sha)))
        .collect();
    let text = format!(
        "# Provenance of this run (written by roadtest evaluate).\n[run]\nsuite_version = {}\ngit_revision = {}\ncreated_utc = {}\nhost = {}\njobs = {}\nshard = {}\nepisodes_in_shard = {}\n\n[protocol]\nname = {}\nfile = {}\nsha256 = {}\nepisodes_total = {}\nseeds = [{}]\ntowns = [{}]\nobservation_contract = {}\nmaps = {{ {} }}\n\n[policy]\nname = {}\nspec = {}\nsha256 = {}\nengine = {}\nkernels = {}\nknows_route = {}\n{}{}\n[vehicle]\nsha256 = {}\n",
        q(&id.suite_version),
        q(p.git_revision),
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
        q(&id.contract),
        maps.join(", "),
        q(&id.policy_name),
        q(p.policy_spec),
        q(&id.policy_sha256),
        q(&id.engine),
        q(&id.kernels),
        id.knows_route,
        // Only where there is one: the runs made before it read the same.
        if id.degrade.is_empty() {
            String::new()
        } else {
            format!("degrade = {}\n", q(&id.degrade))
        },
        p.note
            .map(|n| format!("note = {}\n", q(n)))
            .unwrap_or_default(),
        q(&id.vehicle_sha256),
    );
    write_file(&dir.join(RUN_FILE), text.as_bytes())
}

/// The identity and shard (`i/N`) recorded in a run directory's `run.toml`.
pub fn read_run_toml(dir: &Path) -> Result<(RunIdentity, String), RunError> {
    let path = dir.join(RUN_FILE);
    let shown = path.display().to_string();
    let text = crate::fsutil::read_to_string(&path).map_err(io(&path, "read"))?;
    let t: toml::Table = text
        .parse()
        .map_err(|e| RunError::Invalid(format!("{shown}: not a run file: {e}")))?;
    let get = |table: &str, key: &str| -> Result<String, RunError> {
        let v = t
            .get(table)
            .and_then(|s| s.get(key))
            .ok_or_else(|| RunError::Invalid(format!("{shown}: missing {table}.{key}")))?;
        Ok(match v {
            toml::Value::String(s) => s.clone(),
            toml::Value::Integer(i) => i.to_string(),
            _ => {
                return Err(RunError::Invalid(format!(
                    "{shown}: {table}.{key} is not a string or an integer"
                )));
            }
        })
    };
    let total: usize = get("protocol", "episodes_total")?.parse().map_err(|_| {
        RunError::Invalid(format!("{shown}: protocol.episodes_total is not a count"))
    })?;
    let table = t
        .get("protocol")
        .and_then(|p| p.get("maps"))
        .and_then(|m| m.as_table())
        .ok_or_else(|| {
            RunError::Invalid(format!(
                "{shown}: missing protocol.maps (a run of an older roadtest: run it again)"
            ))
        })?;
    let mut maps: Vec<(String, String)> = Vec::new();
    for (town, sha) in table {
        let sha = sha.as_str().ok_or_else(|| {
            RunError::Invalid(format!("{shown}: protocol.maps.{town} is not a string"))
        })?;
        maps.push((town.clone(), sha.to_string()));
    }
    Ok((
        RunIdentity {
            suite_version: get("run", "suite_version")?,
            contract: get("protocol", "observation_contract")?,
            vehicle_sha256: get("vehicle", "sha256")?,
            maps,
            protocol_name: get("protocol", "name")?,
            protocol_file: get("protocol", "file")?,
            protocol_sha256: get("protocol", "sha256")?,
            policy_name: get("policy", "name")?,
            policy_sha256: get("policy", "sha256")?,
            engine: get("policy", "engine")?,
            kernels: t
                .get("policy")
                .and_then(|p| p.get("kernels"))
                .and_then(|v| v.as_str())
                .unwrap_or_default()
                .to_string(),
            degrade: t
                .get("policy")
                .and_then(|p| p.get("degrade"))
                .and_then(|v| v.as_str())
                .unwrap_or_default()
                .to_string(),
            episodes_total: total,
            knows_route: t
                .get("policy")
                .and_then(|p| p.get("knows_route"))
                .and_then(|v| v.as_bool())
                .ok_or_else(|| {
                    RunError::Invalid(format!(
                        "{shown}: missing policy.knows_route (a run of an older roadtest: run it again)"
                    ))
                })?,
        },
        get("run", "shard")?,
    ))
}

/// The file of episode `index` in run directory `dir`.
pub fn episode_path(dir: &Path, index: usize) -> PathBuf {
    dir.join(EPISODES_DIR).join(format!("{index:06}.csv"))
}

/// Write one finished episode's file (header and row), atomically.
pub fn write_episode(dir: &Path, rec: &EpisodeRecord) -> Result<(), RunError> {
    let text = super::record::episodes_csv(std::slice::from_ref(rec));
    write_file(&episode_path(dir, rec.index), text.as_bytes())
}

/// Every finished episode in `dir/episodes/` (temporary files of an interrupted write
/// are ignored).
pub fn read_episodes(dir: &Path) -> Result<Vec<EpisodeRecord>, RunError> {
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
        let text = crate::fsutil::read_to_string(&p).map_err(io(&p, "read"))?;
        out.extend(parse_episodes_csv(&text, &p.display().to_string())?);
    }
    Ok(out)
}

/// `STEM.png` and `STEM.svg` of `chart` in `dir`.
fn write_chart(dir: &Path, stem: &str, chart: &impl crate::viz::Chart) -> Result<(), RunError> {
    let failed = |e: crate::viz::VizError| RunError::Invalid(format!("{stem}: {e}"));
    write_file(
        &dir.join(format!("{stem}.svg")),
        crate::viz::chart::svg(chart).map_err(failed)?.as_bytes(),
    )?;
    write_file(
        &dir.join(format!("{stem}.png")),
        &crate::viz::chart::png(chart).map_err(failed)?,
    )
}

/// Write every output of `records` of `policy_name`'s run into `dir`; returns the report
/// they came from.
pub fn write_outputs(
    dir: &Path,
    protocol: &Protocol,
    records: &[EpisodeRecord],
    policy_name: &str,
) -> Result<RunReport, RunError> {
    let mut seen = std::collections::BTreeSet::new();
    for r in records {
        if !seen.insert(r.index) {
            return Err(RunError::Invalid(format!(
                "episode {} appears twice",
                r.index
            )));
        }
    }
    let report = RunReport::new(protocol, records);
    write_file(&dir.join("episodes.csv"), report.episodes_csv().as_bytes())?;
    write_file(&dir.join("summary.csv"), report.summary_csv().as_bytes())?;
    if let (Some(grid), Some(rule)) = (&report.recovery, protocol.recovery()) {
        write_file(&dir.join("recovery.csv"), grid.csv().as_bytes())?;
        let name = format!("{policy_name} on {}", report.protocol);
        write_chart(dir, "recovery", &grid.heatmap(&name, rule))?;
        write_chart(dir, "recovery_curve", &grid.curve(&name, rule))?;
        write_chart(dir, "time_to_recover", &grid.time_to_recover(&name, rule))?;
    }
    Ok(report)
}

/// The episodes of shard directories `dirs` joined: one protocol and policy, every
/// episode of the protocol exactly once. Returns the first shard's identity.
pub fn join_shards(dirs: &[PathBuf]) -> Result<(RunIdentity, Vec<EpisodeRecord>), RunError> {
    let Some(first_dir) = dirs.first() else {
        return Err(RunError::Invalid("no shard directories to merge".into()));
    };
    let (first, _) = read_run_toml(first_dir)?;
    let mut records = Vec::new();
    // Which directory each episode came from, to name both of a duplicate.
    let mut from: std::collections::BTreeMap<usize, &Path> = std::collections::BTreeMap::new();
    let mut repeated: Vec<String> = Vec::new();
    for dir in dirs {
        let (id, shard) = read_run_toml(dir)?;
        let differs = first.differences(&id);
        if !differs.is_empty() {
            return Err(RunError::Invalid(format!(
                "{}: shard {shard} is not of the same run as {}: {} differ",
                dir.display(),
                first_dir.display(),
                differs.join(", ")
            )));
        }
        for r in read_episodes(dir)? {
            if let Some(earlier) = from.insert(r.index, dir) {
                repeated.push(format!(
                    "episode {} in {} and {}",
                    r.index,
                    earlier.display(),
                    dir.display()
                ));
            }
            records.push(r);
        }
    }
    if let Some(first_repeat) = repeated.first() {
        return Err(RunError::Invalid(format!(
            "{} episodes appear in more than one shard (first: {first_repeat}): merge each shard once",
            repeated.len()
        )));
    }
    records.sort_by_key(|r: &EpisodeRecord| r.index);
    if records.len() != first.episodes_total {
        return Err(RunError::Invalid(format!(
            "the shards hold {} of the protocol's {} episodes",
            records.len(),
            first.episodes_total
        )));
    }
    Ok((first, records))
}

/// An exclusive lock on run directory `dir` (its `.lock` file), held until dropped: a
/// second writer into the same directory is refused rather than mixing two runs. On a file
/// system without locks (some cluster mounts) the run goes on unlocked: refusing to run
/// there would be worse.
pub fn lock(dir: &Path) -> Result<std::fs::File, RunError> {
    let path = dir.join(".lock");
    crate::fsutil::try_lock_file(&path)
        .map_err(io(&path, "create"))?
        .ok_or_else(|| {
            RunError::Invalid(format!(
                "{}: another roadtest process is writing this run directory",
                dir.display()
            ))
        })
}

/// A finished run's identity and episodes (its `run.toml` and `episodes.csv`).
pub fn read_finished(dir: &Path) -> Result<(RunIdentity, Vec<EpisodeRecord>), RunError> {
    let (id, _) = read_run_toml(dir)?;
    let path = dir.join("episodes.csv");
    let text = crate::fsutil::read_to_string(&path).map_err(|e| {
        RunError::Invalid(format!(
            "{}: cannot read it ({e}); a run writes episodes.csv when it finishes: finish it with evaluate --resume, or merge its shards",
            path.display()
        ))
    })?;
    let records = parse_episodes_csv(&text, &path.display().to_string())?;
    Ok((id, records))
}

/// Whether `dir` holds a run already (its `run.toml`).
pub fn holds_run(dir: &Path) -> bool {
    dir.join(RUN_FILE).exists()
}

/// Create `dir/episodes/`.
pub fn create(dir: &Path) -> Result<(), RunError> {
    let eps = dir.join(EPISODES_DIR);
    std::fs::create_dir_all(&eps).map_err(io(&eps, "create"))
}

/// Whether a run of `id` (shard `index/count`) may go into `dir`: never over another run
/// unless resuming, and a resumed run must be the same run, identity and shard (else the
/// parts that differ, named).
pub fn check_resume(
    dir: &Path,
    id: &RunIdentity,
    shard: (usize, usize),
    resume: bool,
) -> Result<(), RunError> {
    let has_run = holds_run(dir);
    if has_run && !resume {
        return Err(RunError::Invalid(format!(
            "{}: holds a run already; pass --resume to continue it, or choose another --out",
            dir.display()
        )));
    }
    if !resume {
        return Ok(());
    }
    if !has_run {
        return Err(RunError::Invalid(format!(
            "--resume: {} holds no run (no run.toml)",
            dir.display()
        )));
    }
    let (old, old_shard) = read_run_toml(dir)?;
    let mut differs = old.differences(id);
    let shard = format!("{}/{}", shard.0, shard.1);
    if old_shard != shard {
        differs.push(format!("shard ({old_shard} vs {shard})"));
    }
    if !differs.is_empty() {
        return Err(RunError::Invalid(format!(
            "--resume: {} holds another run than this command would make: {} differ",
            dir.display(),
            differs.join(", ")
        )));
    }
    Ok(())
}

/// `runs/PROTOCOL-POLICY-TIME/`, where a run goes when it is not told.
pub fn default_dir(protocol: &str, policy: &str) -> PathBuf {
    let stamp: String = utc_now().chars().filter(|c| c.is_ascii_digit()).collect();
    let name = format!("{protocol}-{policy}-{}", &stamp[..14]);
    PathBuf::from("runs").join(path_safe(&name))
}

/// `name` as one safe path component: letters, digits, `.`, `_` and `-`; anything else
/// (a separator, `..`) becomes `_`.
fn path_safe(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    s.trim_start_matches('.').replace("..", "_")
}

#[cfg(test)]
#[path = "rundir_tests.rs"]
mod tests;
