//! `roadtest verify RUN`: make a finished run again from what its `run.toml` records
//! (protocol, policy, engine, kernels, shard) and say whether every episode comes out
//! byte for byte as the run's `episodes.csv` has it, or name the first episode and
//! column that does not. `--sample N` re-runs N of its episodes, chosen by `--seed`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};
use bench_core::eval::run::record::{EpisodeRecord, csv_text};
use bench_core::eval::run::rundir;
use clap::{Args, Parser};

use super::evaluate::{self, EvaluateArgs};
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest verify results/recovery-bundled --sample 24\n  roadtest verify results/unseen-town-carla-expert --maps-dir carla-maps\n  roadtest verify results/leaderboard.csv --row 3 --sample 24   (the row, then its run)\n\nExit codes: 0 every episode re-ran byte-identical, 1 one differs (named), 2 the run cannot be re-made here."
)]
pub struct VerifyArgs {
    /// A finished run directory (or a merged one), or a leaderboard CSV with --row.
    run: PathBuf,
    /// The row of a leaderboard CSV to verify (1 = the first after the header): its
    /// numbers must be what its run's episodes give, then the run is re-made.
    #[arg(long)]
    row: Option<usize>,
    /// Re-run only this many of its episodes (chosen by --seed), for a quick check.
    #[arg(long)]
    sample: Option<usize>,
    /// Which episodes --sample takes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    remake: Remake,
}

/// `evaluate`'s arguments as the user types them (parsed by clap, as evaluate's are).
#[derive(Parser)]
struct AsEvaluate {
    #[command(flatten)]
    args: EvaluateArgs,
}

/// The episodes `--sample N --seed S` takes: the N whose SHA-256 of (seed, index) is
/// least, so another N takes a superset and another seed other episodes.
fn sample(records: &[EpisodeRecord], n: usize, seed: u64) -> Vec<usize> {
    let mut keyed: Vec<(String, usize)> = records
        .iter()
        .map(|r| {
            let key = format!("{seed}:{}", r.index);
            (bench_core::fsutil::sha256_hex(key.as_bytes()), r.index)
        })
        .collect();
    keyed.sort();
    let mut chosen: Vec<usize> = keyed.into_iter().take(n).map(|(_, i)| i).collect();
    chosen.sort_unstable();
    chosen
}

/// The first column in which two episode rows differ: (column, recorded, re-run).
fn first_difference(
    recorded: &EpisodeRecord,
    rerun: &EpisodeRecord,
) -> Option<(String, String, String)> {
    let mut rerun = rerun.clone();
    // A run from before `off_road_m` has none to compare.
    if recorded.off_road_m.is_none() {
        rerun.off_road_m = None;
    }
    let text = csv_text([recorded.clone(), rerun], EpisodeRecord::default());
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().ok()?.clone();
    let rows: Vec<csv::StringRecord> = reader.records().filter_map(|r| r.ok()).collect();
    let (a, b) = (rows.first()?, rows.get(1)?);
    (header.iter().zip(a.iter().zip(b.iter())))
        .find(|(_, (x, y))| x != y)
        .map(|(c, (x, y))| (c.to_string(), x.to_string(), y.to_string()))
}

pub fn run(ctx: &Context, mut args: VerifyArgs) -> Result<ExitCode> {
    if args.run.is_file() || args.row.is_some() {
        let Some(n) = args.row else {
            bail!(BadInput(format!(
                "{} is a file: name the leaderboard row to verify with --row N",
                args.run.display()
            )));
        };
        match check_row(ctx, &args.run, n)? {
            Ok(dir) => args.run = dir,
            Err(why) => {
                println!("{why}");
                return Ok(ExitCode::from(1));
            }
        }
    }
    verify_run(ctx, &args)
}

/// Row `n` of leaderboard `board` against its run's episodes: Ok(the run's folder) when
/// every field is what the episodes give, else Err(the first field that is not).
fn check_row(
    ctx: &Context,
    board: &std::path::Path,
    n: usize,
) -> Result<std::result::Result<PathBuf, String>> {
    use bench_core::eval::outputs::leaderboard::{self, LeaderboardRow};
    let rows = leaderboard::read(board)?;
    let row = n.checked_sub(1).and_then(|i| rows.get(i)).ok_or_else(|| {
        BadInput(format!(
            "--row {n}: {} has rows 1..={}",
            board.display(),
            rows.len()
        ))
    })?;
    let dir = PathBuf::from(&row.run_dir);
    let (id, records) = rundir::read_finished(&dir).map_err(|e| {
        BadInput(format!(
            "{} row {n}: its run {} cannot be read ({e}); run verify from the folder the row's run_dir is relative to",
            board.display(),
            dir.display()
        ))
    })?;
    let file = super::builtin::resolve(&id.protocol_file)?;
    let (protocol, _, sha) = super::resolve::load_protocol(ctx, &file.display().to_string())?;
    if sha != id.protocol_sha256 {
        bail!(BadInput(format!(
            "{}: the protocol file {} is not the one the run recorded (sha256 differs)",
            dir.display(),
            file.display()
        )));
    }
    let report = bench_core::eval::RunReport::new(&protocol, &records);
    let derived = LeaderboardRow::new(
        &id,
        protocol.protocol.kind.as_str(),
        report.overall(),
        &row.git_revision,
        &row.created_utc,
        &dir,
    );
    let fields = |r: &LeaderboardRow| -> Result<Vec<(String, String)>> {
        let text = bench_core::eval::run::record::csv_text([r.clone()], LeaderboardRow::default());
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let header = reader.headers()?.clone();
        let values = reader.records().next().transpose()?.unwrap_or_default();
        Ok(header
            .iter()
            .map(String::from)
            .zip(values.iter().map(String::from))
            .collect())
    };
    let (recorded, remade) = (fields(row)?, fields(&derived)?);
    if let Some(((column, was), (_, now))) = recorded.iter().zip(&remade).find(|(a, b)| a != b) {
        return Ok(Err(format!(
            "verify {} row {n} ({}, {}): column `{column}` is {was} in the leaderboard and {now} from {}'s episodes",
            board.display(),
            row.protocol,
            row.policy,
            dir.display()
        )));
    }
    println!(
        "{} row {n} ({}, {}): every field is what {}'s {} episodes give",
        board.display(),
        row.protocol,
        row.policy,
        dir.display(),
        records.len()
    );
    Ok(Ok(dir))
}

/// The plan that makes the run in `run` again here from its `run.toml`, writing into a
/// fresh temporary folder (`plan.out`) and keeping replays as `record` says; the run's
/// recorded episodes beside it. Refused when this machine would make another run (any
/// identity field but native kernels differs).
pub(super) fn remake(
    ctx: &Context,
    run: &std::path::Path,
    opts: &Remake,
    record: &str,
) -> Result<(Vec<EpisodeRecord>, evaluate::Plan)> {
    let (recorded, records) = rundir::read_finished(run)?;
    let run_toml = run.join(rundir::RUN_FILE);
    let table: toml::Table = bench_core::fsutil::read_to_string(&run_toml)
        .with_context(|| format!("{}: cannot read", run_toml.display()))?
        .parse()
        .map_err(|e| BadInput(format!("{}: {e}", run_toml.display())))?;
    let field = |t: &str, k: &str| {
        (table.get(t).and_then(|s| s.get(k)).and_then(|v| v.as_str()))
            .unwrap_or_default()
            .to_string()
    };
    let spec = field("policy", "spec");
    if spec.starts_with("merged from") {
        bail!(BadInput(format!(
            "{}: a merged run records no policy argument; use one of its shards",
            run.display()
        )));
    }
    let protocol = super::builtin::resolve(&recorded.protocol_file)?;
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let tmp = std::env::temp_dir().join(format!(
        "roadtest-remake-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    let mut argv: Vec<String> = ["evaluate", "--protocol"].map(String::from).to_vec();
    argv.push(protocol.display().to_string());
    argv.extend(["--policy".into(), spec.clone()]);
    let engine = recorded.engine.split('/').next().unwrap_or("auto");
    argv.extend([
        "--engine".into(),
        if engine == "builtin" { "auto" } else { engine }.into(),
    ]);
    if matches!(recorded.engine.as_str(), "tract" | "onnxruntime") {
        argv.push("--single-graph".into());
    }
    if recorded.kernels == policies::onnx::EXACT {
        argv.extend(["--kernels".into(), "exact".into()]);
    }
    if !recorded.degrade.is_empty() {
        argv.extend(["--degrade".into(), recorded.degrade.clone()]);
    }
    argv.extend(["--shard".into(), field("run", "shard")]);
    argv.extend(["--out".into(), tmp.display().to_string()]);
    argv.extend(["--record".into(), record.into()]);
    if let Some(j) = opts.jobs {
        argv.extend(["--jobs".into(), j.to_string()]);
    }
    if let Some(m) = &opts.maps_dir {
        argv.extend(["--maps-dir".into(), m.display().to_string()]);
    }
    if let Some(v) = &opts.vehicle {
        argv.extend(["--vehicle".into(), v.display().to_string()]);
    }
    let eval_args = AsEvaluate::try_parse_from(&argv)
        .map_err(|e| {
            BadInput(format!(
                "{}: cannot re-make its evaluate command: {e}",
                run_toml.display()
            ))
        })?
        .args;
    let mut plan = evaluate::plan(ctx, &eval_args)?;
    let mut differs = recorded.differences(&plan.id);
    // Native kernels of another CPU (or unrecorded) are the one difference a remake runs
    // across: whether the bits survive it is what it finds out.
    let kernels_only = |d: &String| d.starts_with("kernels (");
    if let Some(k) = differs.iter().find(|d| kernels_only(d)) {
        eprintln!(
            "warning: {k}: the run was not made on exact kernels here; a network's last bits follow the CPU (docs/evaluation.md)"
        );
    }
    differs.retain(|d| !kernels_only(d));
    if !differs.is_empty() {
        bail!(BadInput(format!(
            "{}: this machine would make another run: {} differ",
            run.display(),
            differs.join(", ")
        )));
    }
    plan.out = tmp;
    Ok((records, plan))
}

/// Where a run is made again: what `run.toml` cannot say about this machine.
#[derive(Args, Clone, Default)]
pub struct Remake {
    /// Worker threads (default: all cores; the bytes do not depend on it).
    #[arg(long)]
    jobs: Option<usize>,
    /// The folder of OpenDRIVE maps the run's protocol read (towns_from_maps_dir).
    #[arg(long)]
    maps_dir: Option<PathBuf>,
    /// The vehicle spec the run used, when not the built-in sedan.
    #[arg(long)]
    vehicle: Option<PathBuf>,
}

impl Remake {
    /// The remake of a run this process has just made with these arguments.
    pub(super) fn for_run(
        jobs: Option<usize>,
        maps_dir: Option<PathBuf>,
        vehicle: Option<PathBuf>,
    ) -> Self {
        Self {
            jobs,
            maps_dir,
            vehicle,
        }
    }
}

fn verify_run(ctx: &Context, args: &VerifyArgs) -> Result<ExitCode> {
    let (records, mut plan) = remake(ctx, &args.run, &args.remake, "none")?;
    let tmp = plan.out.clone();
    let chosen: Vec<usize> = match args.sample {
        Some(n) => sample(&records, n, args.seed),
        None => records.iter().map(|r| r.index).collect(),
    };
    plan.specs
        .retain(|s| chosen.binary_search(&s.index).is_ok());
    rundir::create(&plan.out)?;
    let started = std::time::Instant::now();
    evaluate::run_pending(&plan)?;
    let rerun = rundir::read_episodes(&plan.out)?;
    let _ = std::fs::remove_dir_all(&tmp);
    let mut first = None;
    let mut differing = 0;
    for new in &rerun {
        let Some(old) = records.iter().find(|r| r.index == new.index) else {
            continue;
        };
        if let Some(d) = first_difference(old, new) {
            differing += 1;
            first.get_or_insert((old.clone(), d));
        }
    }
    let secs = started.elapsed().as_secs_f64();
    match first {
        None if rerun.len() == chosen.len() => {
            println!(
                "verify {}: {} of {} episodes re-run in {secs:.1} s, every one byte-identical",
                args.run.display(),
                rerun.len(),
                records.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        None => bail!(
            "{}: {} of {} chosen episodes re-ran",
            args.run.display(),
            rerun.len(),
            chosen.len()
        ),
        Some((r, (column, was, now))) => {
            println!(
                "verify {}: {differing} of {} episodes re-run differ; the first, episode {} ({}, route {}, seed {}, {}): column `{column}` is {was} in episodes.csv and {now} re-run",
                args.run.display(),
                rerun.len(),
                r.index,
                r.town,
                r.route,
                r.seed,
                r.condition
            );
            Ok(ExitCode::from(1))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_fixed_by_its_seed_and_grows_by_supersets() {
        let records: Vec<EpisodeRecord> = (0..50)
            .map(|index| EpisodeRecord {
                index,
                ..EpisodeRecord::default()
            })
            .collect();
        let five = sample(&records, 5, 0);
        assert_eq!(five.len(), 5);
        assert_eq!(five, sample(&records, 5, 0));
        assert!(five.iter().all(|i| sample(&records, 10, 0).contains(i)));
        assert_ne!(five, sample(&records, 5, 1));
    }

    #[test]
    fn the_first_differing_column_is_named() {
        let a = EpisodeRecord {
            progress_m: 31.196243,
            ..EpisodeRecord::default()
        };
        let b = EpisodeRecord {
            progress_m: 31.196213,
            ..a.clone()
        };
        assert_eq!(first_difference(&a, &a), None);
        assert_eq!(
            first_difference(&a, &b),
            Some(("progress_m".into(), "31.196243".into(), "31.196213".into()))
        );
    }
}
