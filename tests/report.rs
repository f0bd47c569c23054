//! Videos and reports end to end: `replay --video` films the recorded drive (and says
//! so), `report` writes one self-contained page of a run or of two, and the committed
//! example report opens in headless Chromium without console errors, its tables sort,
//! its videos play and its top looks as the committed screenshot does.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{data, evaluate_expert, roadtest, scratch, stderr, stdout};

/// A run of the expert half a second late on every command: it leaves its lane and is
/// put back, so its episodes fail and keep replays. Made once per test binary.
fn late_run() -> PathBuf {
    static RUN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let dir = scratch("report-late");
        let run = dir.join("late");
        let o = evaluate_expert(
            &data("mini-routes.toml"),
            &run,
            &["--degrade", "lag_steps=10"],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let plain = dir.join("plain");
        let o = evaluate_expert(&data("mini-routes.toml"), &plain, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        run
    })
    .clone()
}

fn first_kept(run: &Path) -> usize {
    let mut kept: Vec<usize> = std::fs::read_dir(run.join("replays"))
        .unwrap()
        .filter_map(|e| {
            e.ok()?
                .file_name()
                .to_str()?
                .strip_suffix(".replay")?
                .parse()
                .ok()
        })
        .collect();
    kept.sort();
    kept[0]
}

fn ffmpeg() -> bool {
    Command::new(std::env::var("ROADTEST_FFMPEG").unwrap_or("ffmpeg".into()))
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn a_video_films_the_recorded_drive() {
    let run = late_run();
    let n = first_kept(&run).to_string();
    let dir = scratch("report-video");
    let gif = dir.join("ep.gif");
    let o = roadtest(&[
        "replay",
        run.to_str().unwrap(),
        "--episode",
        &n,
        "--video",
        gif.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    // 400 steps at 10 frames a second of 20 steps: 200 frames, each the recorded step.
    assert!(
        stdout(&o).contains("200 frames (20.0 s at 10 fps, 704x336)"),
        "{}",
        stdout(&o)
    );
    assert!(
        stdout(&o).contains("all 400 steps exactly as the kept replay"),
        "{}",
        stdout(&o)
    );
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]), 704);
    assert_eq!(u16::from_le_bytes([bytes[8], bytes[9]]), 336);
    if ffmpeg() {
        // Each through ffmpeg: the file the command wrote.
        let film = |name: &str| {
            let path = dir.join(name);
            let (run, path_s) = (run.to_str().unwrap(), path.to_str().unwrap());
            let o = roadtest(&["replay", run, "--episode", &n, "--video", path_s]);
            assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
            std::fs::read(&path).unwrap()
        };
        let mp4 = film("ep.mp4");
        assert_eq!(&mp4[4..8], b"ftyp", "an MP4 file starts with its ftyp box");
        let webp = film("ep.webp");
        assert!(
            &webp[..4] == b"RIFF" && &webp[8..12] == b"WEBP",
            "a WebP file is a RIFF WEBP"
        );
        assert!(webp.windows(4).any(|w| w == b"ANIM"), "an animated one");
    } else {
        eprintln!("skipped the MP4 half: no ffmpeg on PATH (ROADTEST_FFMPEG unset)");
    }
    // Bad requests are named, exit 2, and write nothing.
    let avi = dir.join("ep.avi");
    let o = roadtest(&[
        "replay",
        run.to_str().unwrap(),
        "--episode",
        &n,
        "--video",
        avi.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("must end in .mp4, .webp or .gif"),
        "{}",
        stderr(&o)
    );
    assert!(!avi.exists());
    let o = roadtest(&[
        "replay",
        run.to_str().unwrap(),
        "--video",
        gif.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--episode N"), "{}", stderr(&o));
}

fn count(hay: &str, needle: &str) -> usize {
    hay.matches(needle).count()
}

/// `roadtest report ARGS... --out OUT`, which must succeed; the page it wrote.
fn report(args: &[&str], out: &Path) -> String {
    let mut argv = vec!["report"];
    argv.extend_from_slice(args);
    argv.extend(["--out", out.to_str().unwrap()]);
    let o = roadtest(&argv);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let page = std::fs::read_to_string(out).unwrap();
    self_contained(&page);
    page
}

/// Nothing the page loads comes from anywhere but itself.
fn self_contained(page: &str) {
    for attr in [
        "src=\"http",
        "href=\"http",
        "src=\"//",
        "href=\"//",
        "url(http",
        "@import",
    ] {
        assert!(!page.contains(attr), "the page fetches something: {attr}");
    }
}

#[test]
fn a_report_is_one_page_with_tables_films_and_provenance() {
    let run = late_run();
    let out = scratch("report-one").join("r.html");
    let page = report(
        &[
            run.to_str().unwrap(),
            "--videos",
            "2",
            "--video-format",
            "gif",
        ],
        &out,
    );
    for heading in [
        "Headline",
        "By condition",
        "By town",
        "The 2 worst episodes",
        "Episodes",
        "Provenance",
    ] {
        assert!(
            page.contains(&format!("<h2>{heading}</h2>")),
            "no section {heading}"
        );
    }
    let episodes = std::fs::read_to_string(run.join("episodes.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let table = &page[page.find("id=\"episodes\"").unwrap()..];
    let table = &table[..table.find("</table>").unwrap()];
    assert_eq!(
        count(table, "<tr>"),
        episodes + 1,
        "a row per episode and the heading"
    );
    assert_eq!(
        count(&page, "<img class=\"film\" src=\"data:image/gif;base64,"),
        2
    );
    assert!(page.contains("[policy]"), "run.toml is in the provenance");
}

#[test]
fn two_runs_report_the_paired_table_and_where_they_disagree_side_by_side() {
    let run = late_run();
    let plain = run.parent().unwrap().join("plain");
    let out = scratch("report-two").join("r.html");
    let (a, b) = (plain.to_str().unwrap(), run.to_str().unwrap());
    let page = report(&[a, b, "--videos", "1", "--video-format", "gif"], &out);
    assert!(page.contains("<h2>B - A, paired</h2>"));
    assert!(
        page.contains("<th>metric</th>"),
        "the paired table is a table"
    );
    assert_eq!(count(&page, "<div class=\"pair\">"), 1);
    assert_eq!(count(&page, "<img class=\"film\""), 2);
    // Runs of two protocols do not pair.
    let other = scratch("report-two-other").join("run");
    let o = evaluate_expert(&data("mini-recovery.toml"), &other, &["--report"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = std::fs::read_to_string(other.join("report.html")).unwrap();
    assert!(
        page.contains("<h2>Headline</h2>") && page.contains("recovery_rate"),
        "evaluate --report wrote the run's page"
    );
    // compare --report writes the page of two.
    let from_compare = scratch("report-two").join("c.html");
    let o = roadtest(&[
        "compare",
        plain.to_str().unwrap(),
        run.to_str().unwrap(),
        "--report",
        from_compare.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read_to_string(&from_compare)
            .unwrap()
            .contains("<h2>B - A, paired</h2>")
    );
    let o = roadtest(&[
        "report",
        plain.to_str().unwrap(),
        other.to_str().unwrap(),
        "--videos",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("only runs of the same protocol"),
        "{}",
        stderr(&o)
    );
}

/// Where the browser check can run: node, Chromium and playwright-core installed
/// (`.ci/run` installs them); the reason it cannot, else.
fn browser() -> Result<(), String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if Command::new("node").arg("--version").output().is_err() {
        return Err("node is not installed".into());
    }
    let chromium = std::env::var("ROADTEST_CHROMIUM").unwrap_or("/usr/bin/chromium".into());
    if !Path::new(&chromium).exists() {
        return Err(format!(
            "no Chromium at {chromium} (apt-get install chromium)"
        ));
    }
    if !root
        .join("tests/browser/node_modules/playwright-core")
        .is_dir()
    {
        return Err("playwright-core is not installed (npm ci --prefix tests/browser)".into());
    }
    Ok(())
}

fn check_in_browser(page: &Path, shot: &Path) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o = Command::new("node")
        .arg(root.join("tests/browser/check.mjs"))
        .arg(page)
        .arg(shot)
        .output()
        .unwrap();
    let said = stdout(&o);
    assert!(
        o.status.success(),
        "the browser check failed: {said}{}",
        stderr(&o)
    );
    assert!(said.contains("\"passed\":true"), "{said}");
    said
}

fn pixels(png: &Path) -> tiny_skia::Pixmap {
    tiny_skia::Pixmap::decode_png(&std::fs::read(png).unwrap()).unwrap()
}

#[test]
fn the_committed_report_renders_sorts_and_plays_in_chromium() {
    if let Err(why) = browser() {
        eprintln!("skipped: {why}");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let committed = root.join("results/recovery-bundled-v1");
    let shot = scratch("report-browser").join("shot.png");
    let said = check_in_browser(&committed.join("report.html"), &shot);
    assert!(
        said.contains("\"id\":\"episodes\""),
        "the episode table was sorted: {said}"
    );
    assert_eq!(
        count(&said, "\"advanced_s\""),
        10,
        "ten videos played: {said}"
    );
    // The page's top as committed, within a tolerance for font hinting and antialiasing.
    let (now, then) = (pixels(&shot), pixels(&committed.join("report.png")));
    assert_eq!((now.width(), now.height()), (then.width(), then.height()));
    let (mut sum, mut far) = (0u64, 0usize);
    for (a, b) in now.pixels().iter().zip(then.pixels()) {
        let d = [
            a.red().abs_diff(b.red()),
            a.green().abs_diff(b.green()),
            a.blue().abs_diff(b.blue()),
        ];
        sum += d.iter().map(|&x| u64::from(x)).sum::<u64>();
        far += usize::from(d.iter().any(|&x| x > 48));
    }
    let n = now.pixels().len();
    let mean = sum as f64 / (3 * n) as f64;
    let share = far as f64 / n as f64;
    assert!(
        mean <= 4.0 && share <= 0.03,
        "the screenshot moved: mean difference {mean:.2}/255, {:.2} % of pixels far off",
        100.0 * share
    );
}

#[test]
fn a_fresh_report_with_mp4_videos_plays_in_chromium() {
    if let Err(why) = browser() {
        eprintln!("skipped: {why}");
        return;
    }
    if !ffmpeg() {
        eprintln!("skipped: no ffmpeg on PATH");
        return;
    }
    let run = late_run();
    let dir = scratch("report-fresh");
    let out = dir.join("r.html");
    let page = report(&[run.to_str().unwrap(), "--videos", "2"], &out);
    assert_eq!(count(&page, "<video class=\"film\""), 2);
    let said = check_in_browser(&out, &dir.join("shot.png"));
    assert_eq!(count(&said, "\"advanced_s\""), 2, "{said}");
}
