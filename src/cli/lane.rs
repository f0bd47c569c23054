//! `roadtest lane`: write a lane protocol, the episodes of a suite protocol on which a
//! pool of policies of different quality disagree most with a baseline (bench-core's
//! `statistics::lane` ranks them). The lane is the suite's own protocol file with a
//! `[select]` table, so its episodes are the suite's, driven exactly as there.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use bench_core::eval::EpisodeRecord;
use bench_core::eval::run::rundir::{self, RunIdentity};
use bench_core::eval::statistics::lane;
use clap::Args;

use super::resolve::load_protocol;
use super::{BadInput, Context};

#[derive(Args)]
#[command(
    after_help = "Example (the committed CI lane, scenarios/protocols/ci.toml):\n  roadtest lane --protocol recovery --baseline results/recovery-bundled \\\n    --pool results/recovery-bundled-v1 --pool results/recovery-paper \\\n    --pool results/lane-pool/noise-0.1 --pool results/lane-pool/noise-0.2 \\\n    --episodes 240 --name ci --out scenarios/protocols/ci.toml"
)]
pub struct LaneArgs {
    /// The suite protocol the lane is cut from (a name or a file).
    #[arg(long)]
    protocol: String,
    /// A finished run of it by the policy the lane guards (the lane's baseline).
    #[arg(long)]
    baseline: PathBuf,
    /// A finished run of it by another policy (repeatable): worse policies, degraded ones.
    #[arg(long, required = true)]
    pool: Vec<PathBuf>,
    /// Episodes the lane keeps (fewer if fewer tell the pool apart).
    #[arg(long)]
    episodes: usize,
    /// The lane protocol's name.
    #[arg(long, default_value = "ci")]
    name: String,
    /// Where to write the lane protocol.
    #[arg(long)]
    out: PathBuf,
}

/// A finished run of `protocol_sha`, or why it cannot be used.
fn read_run(
    dir: &std::path::Path,
    protocol_sha: &str,
) -> Result<(RunIdentity, Vec<EpisodeRecord>)> {
    let (id, records) = rundir::read_finished(dir)?;
    if id.protocol_sha256 != protocol_sha {
        bail!(BadInput(format!(
            "{}: ran protocol {} ({}), not the lane's suite file ({})",
            dir.display(),
            id.protocol_name,
            &id.protocol_sha256[..12.min(id.protocol_sha256.len())],
            &protocol_sha[..12]
        )));
    }
    Ok((id, records))
}

pub fn run(ctx: &Context, args: LaneArgs) -> Result<ExitCode> {
    if args.episodes == 0 {
        bail!(BadInput("--episodes: must be at least 1".into()));
    }
    if args.name.trim().is_empty() || args.name.contains('"') || args.name.contains('\\') {
        bail!(BadInput(format!(
            "--name {:?}: expected a plain name",
            args.name
        )));
    }
    let (protocol, file, sha) = load_protocol(ctx, &args.protocol)?;
    if protocol.select.is_some() {
        bail!(BadInput(format!(
            "{}: already selects episodes; cut a lane from the full suite protocol",
            file.display()
        )));
    }
    // The lane is written over nothing it reads: the suite file, a run's files.
    let mut inputs = vec![("the suite protocol".to_string(), file.clone())];
    for dir in std::iter::once(&args.baseline).chain(&args.pool) {
        for f in rundir::own_files(dir) {
            inputs.push((format!("a file of run {}", dir.display()), f));
        }
    }
    super::clobber::refuse(&[("--out", &args.out)], &inputs)?;
    let (base_id, baseline) = read_run(&args.baseline, &sha)?;
    if baseline.len() != base_id.episodes_total {
        bail!(BadInput(format!(
            "{}: {} of {} episodes: the baseline must be the whole protocol (merge its shards)",
            args.baseline.display(),
            baseline.len(),
            base_id.episodes_total
        )));
    }
    let mut pool = Vec::new();
    for dir in &args.pool {
        let (id, records) = read_run(dir, &sha)?;
        pool.push((format!("{} ({})", dir.display(), id.policy_name), records));
    }
    let ranked = lane::rank(&baseline, &pool).map_err(BadInput)?;
    let chosen = lane::choose(&ranked, args.episodes);
    if chosen.is_empty() {
        bail!(BadInput(format!(
            "no episode of {} tells the pool apart from the baseline: every run succeeds and fails where {} does; add worse policies to the pool",
            protocol.protocol.name,
            args.baseline.display()
        )));
    }
    let mut rows = vec![(
        format!(
            "{} ({}, the baseline)",
            args.baseline.display(),
            base_id.policy_name
        ),
        lane::success_rate(&baseline, None),
        lane::success_rate(&baseline, Some(&chosen)),
    )];
    for (name, records) in &pool {
        rows.push((
            name.clone(),
            lane::success_rate(records, None),
            lane::success_rate(records, Some(&chosen)),
        ));
    }
    let text = std::str::from_utf8(&bench_core::fsutil::read(&file)?)
        .map_err(|_| BadInput(format!("{}: not UTF-8", file.display())))?
        .to_string();
    let lane_text = lane_file(
        &args,
        &protocol.protocol.name,
        baseline.len(),
        &text,
        &chosen,
        &rows,
    );
    // The file must read back as a protocol selecting exactly these episodes.
    let lane_protocol =
        bench_core::eval::Protocol::from_toml(&args.out.display().to_string(), &lane_text)
            .map_err(|e| anyhow::anyhow!("the lane written would not parse (a bug): {e}"))?;
    debug_assert_eq!(
        lane_protocol.select.map(|s| s.episodes),
        Some(chosen.clone())
    );
    bench_core::fsutil::write(&args.out, lane_text.as_bytes())?;
    println!(
        "{}: {} of {} episodes of {} ({} tell the pool apart)",
        args.out.display(),
        chosen.len(),
        baseline.len(),
        protocol.protocol.name,
        ranked.iter().filter(|r| r.disagree > 0).count()
    );
    println!("{:<80} {:>7} {:>7}", "success rate", "suite", "lane");
    for (name, suite, on_lane) in &rows {
        println!("{name:<80} {suite:>7.3} {on_lane:>7.3}");
    }
    Ok(ExitCode::SUCCESS)
}

/// The lane protocol: how it was made (the command and what each run scores on the
/// suite and on the lane), the suite's file with the lane's name, and `[select]`.
fn lane_file(
    args: &LaneArgs,
    suite: &str,
    suite_episodes: usize,
    suite_text: &str,
    chosen: &[usize],
    rows: &[(String, f64, f64)],
) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# A lane cut from the protocol `{suite}` by `roadtest lane` (docs/evaluation.md, \"The CI\n# lane\"): the {} episodes on which these runs disagree most with the baseline. Made by:\n#   roadtest lane --protocol {} --baseline {} \\",
        chosen.len(),
        args.protocol,
        args.baseline.display()
    );
    for p in &args.pool {
        let _ = writeln!(out, "#     --pool {} \\", p.display());
    }
    let _ = writeln!(
        out,
        "#     --episodes {} --name {} --out {}\n# Success rate (recovered, or completed without help) on the suite and on the lane:",
        args.episodes,
        args.name,
        args.out.display()
    );
    for (name, on_suite, on_lane) in rows {
        let _ = writeln!(out, "#   {on_suite:.3} {on_lane:.3}  {name}");
    }
    out.push('\n');
    let mut table = String::new();
    for line in suite_text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            table = t.to_string();
        }
        if table == "[protocol]" && t.starts_with("name") && t.contains('=') {
            let _ = writeln!(out, "name = \"{}\"", args.name);
        } else if table == "[protocol]" && t.starts_with("description") && t.contains('=') {
            let _ = writeln!(
                out,
                "description = \"{} of the {} episodes of {suite} that tell policies apart (roadtest lane)\"",
                chosen.len(),
                suite_episodes
            );
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out.push_str("\n[select]\n# Indices into the suite's episode list (towns x routes x offsets x seeds).\nepisodes = [\n");
    for chunk in chosen.chunks(14) {
        let items: Vec<String> = chunk.iter().map(|i| i.to_string()).collect();
        let _ = writeln!(out, "    {},", items.join(", "));
    }
    out.push_str("]\n");
    out
}
