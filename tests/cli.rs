//! End-to-end tests of the `roadtest` binary: what a user types, what they get back,
//! and the exit codes CI relies on (0 ok, 1 failed check, 2 bad input).

mod common;

use common::{roadtest, scratch};
use std::path::Path;
use std::process::{Command, Output};

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn towns_list_shows_every_built_in_town_with_its_role() {
    let out = roadtest(&["towns", "list"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    for (town, role) in [
        ("town-a", "train"),
        ("town-b", "train"),
        ("town-c", "unseen"),
        ("town-d", "unseen"),
    ] {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(town))
            .unwrap_or_else(|| panic!("{town} missing:\n{stdout}"));
        assert!(line.contains(role), "{line}");
    }
}

#[test]
fn towns_check_reports_a_built_in_town() {
    let out = roadtest(&["towns", "check", "town-c"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("largest strongly connected component: 100.00 %"),
        "{stdout}"
    );
    assert!(stdout.contains("random routes found: 400/400"), "{stdout}");
    assert!(stdout.contains("warnings: none"), "{stdout}");
}

#[test]
fn towns_check_refuses_bad_maps_with_exit_code_2() {
    let dir = scratch("bad-maps");
    let truncated = dir.join("truncated.xodr");
    std::fs::write(
        &truncated,
        "<OpenDRIVE><header revMajor=\"1\"/><road id=\"1\" length=\"5\"",
    )
    .unwrap();
    let no_driving = dir.join("sidewalk.xodr");
    std::fs::write(&no_driving, r#"<OpenDRIVE><header revMajor="1" revMinor="4"/>
<road id="1" length="10" junction="-1"><planView><geometry s="0" x="0" y="0" hdg="0" length="10"><line/></geometry></planView>
<lanes><laneSection s="0"><center><lane id="0" type="none"/></center><right><lane id="-1" type="sidewalk"><width sOffset="0" a="2" b="0" c="0" d="0"/></lane></right></laneSection></lanes></road></OpenDRIVE>"#).unwrap();
    let missing = dir.join("missing.xodr");
    // A driving lane of zero width (town-a with its first 3.5 m lane made 0 m).
    let zero_width = dir.join("zero-width.xodr");
    let town_a = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/towns/town-a.xodr"),
    )
    .unwrap();
    std::fs::write(
        &zero_width,
        town_a.replacen("a=\"3.500000\"", "a=\"0.000000\"", 1),
    )
    .unwrap();
    // A folder where a map file is expected.
    let folder = dir.join("folder.xodr");
    std::fs::create_dir_all(&folder).unwrap();
    for (path, needle) in [
        (&truncated, "not a usable OpenDRIVE file"),
        (&no_driving, "no driving lanes"),
        (&missing, "no such file"),
        (&zero_width, "no car fits there"),
        (&folder, "a folder, not an OpenDRIVE file"),
    ] {
        let out = roadtest(&["towns", "check", path.to_str().unwrap()]);
        let (_, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{}: {stderr}", path.display());
        assert!(
            stderr.contains(path.to_str().unwrap()) && stderr.contains(needle),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let out = roadtest(&[
        "towns",
        "show",
        "no-such-town",
        "--png",
        dir.join("x.png").to_str().unwrap(),
    ]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("no-such-town") && stderr.contains("town-a"),
        "{stderr}"
    );
}

#[test]
fn towns_show_writes_a_png_with_a_route() {
    let dir = scratch("show");
    let png = dir.join("town-a.png");
    let out = roadtest(&[
        "towns",
        "show",
        "town-a",
        "--png",
        png.to_str().unwrap(),
        "--route-from",
        "3",
        "--turns",
        "right,left",
        "--max-px",
        "600",
    ]);
    assert!(out.status.success(), "{}", text(&out).1);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // A maneuver the junction does not offer is a clear error.
    let out = roadtest(&[
        "towns",
        "show",
        "town-a",
        "--png",
        png.to_str().unwrap(),
        "--route-from",
        "3",
        "--turns",
        "left",
    ]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("no Left branch"), "{stderr}");
}

#[test]
fn towns_generate_check_confirms_committed_towns() {
    let out = roadtest(&["towns", "generate", "--check"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert_eq!(stdout.matches("identical").count(), 4, "{stdout}");
}

#[test]
fn bench_map_runs_and_reports_ratios() {
    let out = roadtest(&["bench", "map", "--map", "town-b", "--rounds", "1"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("xodr nearest_lane (baseline)") && stdout.contains("LaneTracker::update"),
        "{stdout}"
    );
}

#[cfg(unix)]
#[test]
fn a_closed_output_pipe_ends_the_command_without_a_panic() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_roadtest"))
        .args(["towns", "check", "town-a", "town-b", "town-c", "town-d"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away, as `| head -1` does
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[1..4], b"PNG", "{} is a PNG", path.display());
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn render_writes_what_the_policy_sees() {
    let dir = scratch("render");
    let out = roadtest(&[
        "render",
        "--town",
        "town-b",
        "--spawn",
        "2",
        "--steps",
        "30",
        "--debug-waypoints",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("0 collisions, 0 vehicle collisions, 0 off-road events"),
        "{stdout}"
    );
    assert_eq!(png_size(&dir.join("rgb.png")), (96, 96));
    assert_eq!(png_size(&dir.join("rgb_224.png")), (224, 224));
    assert_eq!(png_size(&dir.join("lidar_bev.png")), (256, 256));
    for f in ["rgb_x4.png", "waypoints.png", "trajectory.png"] {
        assert!(png_size(&dir.join(f)).0 > 0);
    }
}

#[test]
fn render_rejects_a_spawn_point_the_town_lacks() {
    let dir = scratch("render-bad");
    let out = roadtest(&[
        "render",
        "--town",
        "town-b",
        "--spawn",
        "9999",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--spawn 9999") && stderr.contains("spawn points"),
        "{stderr}"
    );
}

#[test]
fn bench_video_reports_each_pass_against_driving() {
    let out = roadtest(&["bench", "video", "--steps", "20"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("10 frames of 704x336 at 10 fps"),
        "{stdout}"
    );
    for row in [
        "drive (expert, full rig)",
        "drive + draw frames",
        "drive + draw + GIF",
    ] {
        assert!(stdout.contains(row), "{row} missing:\n{stdout}");
    }
}

#[test]
fn bench_sim_reports_every_configuration() {
    let out = roadtest(&[
        "bench", "sim", "--map", "town-b", "--steps", "5", "--rounds", "1",
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    for row in [
        "physics + monitor (baseline)",
        "+ LiDAR",
        "+ camera",
        "full rig",
        "expert act",
    ] {
        assert!(stdout.contains(row), "{row} missing:\n{stdout}");
    }
}
