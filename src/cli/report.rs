//! `roadtest report RUN [RUN_B]`: one self-contained `report.html` of a run (the headline
//! with intervals, per-condition and per-town tables, the run's pictures, the ten worst
//! episodes filmed, a sortable episode table, provenance), or of two runs of a protocol
//! (the paired table and, side by side, the first episodes whose success differs). The
//! markup is bench-core's (`eval::outputs::html`); the episodes are filmed by
//! [`super::film`], made again from each run's identity.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result};
use bench_core::eval::outputs::html::{self, Media, Section};
use bench_core::eval::run::replay::{self, Replay};
use bench_core::eval::run::rundir;
use bench_core::eval::statistics::lane::success;
use bench_core::eval::{EpisodeRecord, Protocol, RunIdentity, RunReport};
use bench_core::viz::video::{self, VideoKind};
use clap::{Args, ValueEnum};

use super::film::run_name as name;
use super::verify::{Remake, remake};
use super::{BadInput, Context};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FormatArg {
    /// H.264 in `<video>` (needs ffmpeg).
    Mp4,
    /// Animated GIF (pure Rust).
    Gif,
}

#[derive(Args)]
#[command(
    after_help = "Examples:\n  roadtest report results/recovery-bundled-v1\n  roadtest report runs/base runs/pr --out pr.html\n  roadtest report runs/my-run --videos 0          (tables only, no episode made again)\n\nVideos are MP4 where ffmpeg runs, else GIF (--video-format says which)."
)]
pub struct ReportArgs {
    /// A finished run; or two (A, then B) of the same protocol to compare.
    #[arg(required = true, num_args = 1..=2, value_name = "RUN")]
    runs: Vec<PathBuf>,
    /// Where to write the page (default: RUN/report.html; for two runs, B/report-vs-A.html).
    #[arg(long)]
    out: Option<PathBuf>,
    /// How many episodes to film: the worst of one run, the first that disagree of two.
    #[arg(long, default_value_t = 10)]
    videos: usize,
    /// The videos' format (default: mp4 where ffmpeg runs, else gif).
    #[arg(long, value_enum)]
    video_format: Option<FormatArg>,
    #[command(flatten)]
    remake: Remake,
}

/// A run, read once.
struct Run {
    dir: PathBuf,
    id: RunIdentity,
    records: Vec<EpisodeRecord>,
    protocol: Protocol,
    run_toml: String,
}

fn read_run(dir: &Path) -> Result<Run> {
    let (id, records) = rundir::read_finished(dir)?;
    let file = super::builtin::resolve(&id.protocol_file)?;
    let text = bench_core::fsutil::read_to_string(&file).map_err(|e| {
        BadInput(format!(
            "{}: cannot read the run's protocol: {e}",
            file.display()
        ))
    })?;
    let protocol = Protocol::from_toml(&file.display().to_string(), &text)
        .map_err(|e| BadInput(e.to_string()))?;
    let run_toml = bench_core::fsutil::read_to_string(dir.join(rundir::RUN_FILE))
        .with_context(|| format!("{}: cannot read {}", dir.display(), rundir::RUN_FILE))?;
    Ok(Run {
        dir: dir.to_path_buf(),
        id,
        records,
        protocol,
        run_toml,
    })
}

/// Films episodes of one run; remembers why it cannot, once.
struct Camera<'a> {
    ctx: &'a Context,
    remake: &'a Remake,
    kind: VideoKind,
}

impl Camera<'_> {
    /// Each of `episodes` of `run` filmed, or the one reason none could be.
    fn film(
        &self,
        run: &Run,
        episodes: &[usize],
    ) -> std::result::Result<Vec<(usize, Media)>, String> {
        if episodes.is_empty() {
            return Ok(Vec::new());
        }
        let (_, plan) =
            remake(self.ctx, &run.dir, self.remake, "none").map_err(|e| format!("{e:#}"))?;
        let bar = super::progress_bar(episodes.len() as u64, "videos");
        let mut out = Vec::new();
        // Each town built once, however many of its episodes are filmed.
        let mut towns: Vec<bench_core::eval::Town> = Vec::new();
        for &n in episodes {
            let rec = run
                .records
                .iter()
                .find(|r| r.index == n)
                .expect("an episode of the run");
            let kept = replay::path(&run.dir, n);
            let recorded: Option<Replay> = bench_core::fsutil::read(&kept)
                .ok()
                .and_then(|b| Replay::decode(&b, &kept.display().to_string()).ok());
            let title = super::film::title(&run.dir, rec, &plan);
            let window = super::film::report_window(rec.steps as usize, recorded.as_ref());
            let at = match towns.iter().position(|t| t.name == rec.town) {
                Some(i) => i,
                None => {
                    towns.push(
                        plan.town(&rec.town)
                            .map_err(|e| format!("episode {n}: {e:#}"))?,
                    );
                    towns.len() - 1
                }
            };
            let filmed = super::film::film(
                &plan,
                &towns[at],
                n,
                self.kind,
                title,
                recorded.as_ref(),
                window,
            )
            .map_err(|e| format!("episode {n}: {e:#}"))?;
            if let Some(Some(t)) = filmed.against_record {
                eprintln!(
                    "warning: {} episode {n}: the film differs from the kept replay from step {t}",
                    run.dir.display()
                );
            }
            out.push((
                n,
                Media {
                    mime: self.kind.mime(),
                    bytes: filmed.bytes,
                },
            ));
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(out)
    }
}

fn figure(media: &Media, caption: &str) -> String {
    format!(
        "<figure>{}<figcaption>{}</figcaption></figure>",
        html::media(media, caption),
        html::esc(caption)
    )
}

/// The run's own pictures (`*.svg` beside its CSV files), inline.
fn pictures(run: &Run) -> Option<Section> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(&run.dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "svg"))
        .collect();
    files.sort();
    let imgs: Vec<String> = files
        .iter()
        .filter_map(|p| {
            let bytes = std::fs::read(p).ok()?;
            Some(html::media(
                &Media {
                    mime: "image/svg+xml",
                    bytes,
                },
                &name(p),
            ))
        })
        .collect();
    (!imgs.is_empty()).then(|| Section {
        heading: "Pictures".into(),
        html: format!("<div class=\"pictures\">{}</div>", imgs.concat()),
    })
}

fn provenance(run: &Run) -> String {
    format!(
        "<p>{}: {} episodes of protocol {} (file {}, sha256 {}), policy {}, engine {}, kernels {}. The run's identity as recorded (<code>run.toml</code>):</p><pre>{}</pre>",
        html::esc(&run.dir.display().to_string()),
        run.records.len(),
        html::esc(&run.id.protocol_name),
        html::esc(&run.id.protocol_file),
        html::esc(&run.id.protocol_sha256),
        html::esc(&run.id.policy_name),
        html::esc(&run.id.engine),
        html::esc(&run.id.kernels),
        html::esc(&run.run_toml)
    )
}

fn episode_table(run: &Run) -> Result<String> {
    let text = bench_core::eval::episodes_csv(&run.records);
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = r.headers()?.iter().map(String::from).collect();
    let rows: Vec<Vec<String>> = r
        .records()
        .map(|row| row.map(|row| row.iter().map(String::from).collect()))
        .collect::<std::result::Result<_, _>>()?;
    Ok(html::table(&header, &rows, "episodes"))
}

fn videos_section(heading: &str, filmed: std::result::Result<String, String>) -> Section {
    Section {
        heading: heading.into(),
        html: filmed.unwrap_or_else(|why| format!("<p>No videos: {}</p>", html::esc(&why))),
    }
}

/// The page of one run.
fn one(camera: &Camera, run: &Run, videos: usize) -> Result<String> {
    let report = RunReport::new(&run.protocol, &run.records);
    let overall = report.overall();
    let metrics = html::shown_metrics(overall);
    let mut sections = vec![
        Section {
            heading: "Headline".into(),
            html: html::headline(overall, &metrics, "headline"),
        },
        Section {
            heading: "By condition".into(),
            html: html::groups_table("condition", &report.groups, &metrics, "conditions"),
        },
        Section {
            heading: "By town".into(),
            html: html::groups_table("town", &html::by_town(&run.records), &metrics, "towns"),
        },
    ];
    sections.extend(pictures(run));
    let worst = html::worst(&run.records, videos);
    if videos > 0 {
        let filmed = camera.film(run, &worst).map(|films| {
            films
                .iter()
                .map(|(n, m)| {
                    let rec = run
                        .records
                        .iter()
                        .find(|r| r.index == *n)
                        .expect("filmed from the run");
                    figure(m, &html::caption(rec))
                })
                .collect::<String>()
        });
        sections.push(videos_section(
            &format!("The {} worst episodes", worst.len()),
            filmed,
        ));
    }
    sections.push(Section {
        heading: "Episodes".into(),
        html: episode_table(run)?,
    });
    sections.push(Section {
        heading: "Provenance".into(),
        html: provenance(run),
    });
    Ok(html::page(
        &format!("{} · {}", run.id.protocol_name, run.id.policy_name),
        &format!(
            "{}: {} episodes; made by roadtest {}",
            name(&run.dir),
            run.records.len(),
            env!("CARGO_PKG_VERSION")
        ),
        &sections,
    ))
}

/// The page of two runs of one protocol.
fn two(camera: &Camera, a: &Run, b: &Run, videos: usize) -> Result<String> {
    let md = super::compare::tables(&a.dir, &b.dir)?;
    let mut sections = vec![Section {
        heading: "B - A, paired".into(),
        html: html::markdown_tables(&md, "paired"),
    }];
    let disagree: Vec<usize> = a
        .records
        .iter()
        .filter_map(|ra| {
            let rb = b.records.iter().find(|r| r.index == ra.index)?;
            (success(ra) != success(rb)).then_some(ra.index)
        })
        .take(videos)
        .collect();
    if videos > 0 {
        let filmed = camera.film(a, &disagree).and_then(|fa| {
            let fb = camera.film(b, &disagree)?;
            Ok(fa
                .iter()
                .zip(&fb)
                .map(|((n, ma), (_, mb))| {
                    let cap = |run: &Run| {
                        let rec = run
                            .records
                            .iter()
                            .find(|r| r.index == *n)
                            .expect("filmed from the run");
                        format!("{}: {}", name(&run.dir), html::caption(rec))
                    };
                    format!(
                        "<div class=\"pair\">{}{}</div>",
                        figure(ma, &cap(a)),
                        figure(mb, &cap(b))
                    )
                })
                .collect::<String>())
        });
        let heading = format!(
            "The first {} episodes where one succeeded and the other did not",
            disagree.len()
        );
        sections.push(videos_section(&heading, filmed));
    }
    for (label, run) in [("A", a), ("B", b)] {
        let report = RunReport::new(&run.protocol, &run.records);
        let overall = report.overall();
        sections.push(Section {
            heading: format!("{label}: {}", name(&run.dir)),
            html: format!(
                "{}{}",
                html::headline(
                    overall,
                    &html::shown_metrics(overall),
                    &format!("headline-{label}")
                ),
                provenance(run)
            ),
        });
    }
    Ok(html::page(
        &format!(
            "{}: {} vs {}",
            a.id.protocol_name,
            name(&a.dir),
            name(&b.dir)
        ),
        &format!(
            "A = {} ({}), B = {} ({}); made by roadtest {}",
            name(&a.dir),
            a.id.policy_name,
            name(&b.dir),
            b.id.policy_name,
            env!("CARGO_PKG_VERSION")
        ),
        &sections,
    ))
}

/// Write the report of `runs` (one or two) to `out`, filming `videos` episodes; the page's
/// size in bytes.
pub(super) fn write(
    ctx: &Context,
    runs: &[PathBuf],
    out: &Path,
    videos: usize,
    kind: Option<VideoKind>,
    opts: &Remake,
) -> Result<usize> {
    let read: Vec<Run> = runs.iter().map(|d| read_run(d)).collect::<Result<_>>()?;
    let kind = kind.unwrap_or(if video::ffmpeg().is_some() {
        VideoKind::Mp4
    } else {
        VideoKind::Gif
    });
    let camera = Camera {
        ctx,
        remake: opts,
        kind,
    };
    let page = match &read[..] {
        [a] => one(&camera, a, videos)?,
        [a, b] => two(&camera, a, b, videos)?,
        _ => unreachable!("clap takes one or two runs"),
    };
    bench_core::fsutil::write(out, page.as_bytes())?;
    Ok(page.len())
}

pub fn run(ctx: &Context, args: ReportArgs) -> Result<ExitCode> {
    let out = args.out.clone().unwrap_or_else(|| match &args.runs[..] {
        [a] => a.join("report.html"),
        [a, b] => b.join(format!("report-vs-{}.html", name(a))),
        _ => unreachable!("clap takes one or two runs"),
    });
    let kind = args.video_format.map(|f| match f {
        FormatArg::Mp4 => VideoKind::Mp4,
        FormatArg::Gif => VideoKind::Gif,
    });
    if kind == Some(VideoKind::Mp4) && video::ffmpeg().is_none() {
        return Err(BadInput(video::VideoError::NoFfmpeg("mp4").to_string()).into());
    }
    let started = std::time::Instant::now();
    let bytes = write(ctx, &args.runs, &out, args.videos, kind, &args.remake)?;
    println!(
        "wrote {} ({:.0} KB) in {:.1} s",
        out.display(),
        bytes as f64 / 1024.0,
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
