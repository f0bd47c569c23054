//! End-to-end tests of bad input and misuse, one per class: a run's identity (vehicle,
//! map bytes) checked on resume and merge, unambiguous town resolution, gates that cannot
//! silently pass, refusal to overwrite, the jobs cap, absurd map geometry, names that
//! need CSV quoting, and path-safe run names.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{roadtest, scratch, stderr};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A one-episode protocol over `towns` (TOML array items), written to `dir/NAME.toml`.
fn protocol(dir: &Path, name: &str, towns: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "[protocol]\nname = \"{name}\"\nkind = \"routes\"\ntowns = [{towns}]\nseeds = [0]\nepisode_s = 4.0\ninitial_speed_mps = 0.0\non_failure = \"terminate\"\n[routes]\nper_town = 1\nlength_m = 60.0\n"
        ),
    )
    .unwrap();
    path
}

fn evaluate(protocol: &Path, out: &Path, extra: &[&str]) -> Output {
    common::evaluate_expert(protocol.to_str().unwrap(), out, extra)
}

fn code(o: &Output) -> Option<i32> {
    o.status.code()
}

#[test]
fn resume_and_merge_check_vehicle_and_map_bytes() {
    let dir = scratch("robust-identity");
    std::fs::create_dir_all(dir.join("maps")).unwrap();
    let map = dir.join("maps/mytown.xodr");
    std::fs::copy(root().join("scenarios/towns/town-a.xodr"), &map).unwrap();
    // A map path in a protocol resolves against the protocol's folder.
    let p = protocol(&dir, "mine", "\"maps/mytown.xodr\"");
    let run = dir.join("run");
    let o = evaluate(&p, &run, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let toml = std::fs::read_to_string(run.join("run.toml")).unwrap();
    assert!(
        toml.contains("maps = { \"mytown\" = ") && toml.contains("[vehicle]"),
        "{toml}"
    );
    // Another vehicle: refused, and the message says what differs.
    let heavy = dir.join("heavy.toml");
    let sedan = std::fs::read_to_string(root().join("scenarios/vehicles/sedan.toml")).unwrap();
    std::fs::write(
        &heavy,
        sedan.replace("mass_kg = 1600.0", "mass_kg = 2600.0"),
    )
    .unwrap();
    let o = evaluate(
        &p,
        &run,
        &["--resume", "--vehicle", heavy.to_str().unwrap()],
    );
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("vehicle"), "{}", stderr(&o));
    // The map changed under the same path: refused.
    let text = std::fs::read_to_string(&map).unwrap();
    std::fs::write(&map, format!("{text}\n<!-- edited -->\n")).unwrap();
    let o = evaluate(&p, &run, &["--resume"]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("map mytown"), "{}", stderr(&o));
    // Shards of different maps do not merge.
    let other = dir.join("other");
    assert!(evaluate(&p, &other, &[]).status.success());
    let o = roadtest(&[
        "merge",
        "--out",
        dir.join("merged").to_str().unwrap(),
        run.to_str().unwrap(),
        other.to_str().unwrap(),
    ]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("map mytown"), "{}", stderr(&o));
}

#[test]
fn merge_refuses_to_overwrite_a_run_without_force() {
    let dir = scratch("robust-merge");
    let p = protocol(&dir, "one", "\"town-a\"");
    let run = dir.join("run");
    assert!(evaluate(&p, &run, &[]).status.success());
    let merged = dir.join("merged");
    let merge = |extra: &[&str]| {
        let mut args = vec!["merge", "--out", merged.to_str().unwrap()];
        args.extend_from_slice(extra);
        args.push(run.to_str().unwrap());
        roadtest(&args)
    };
    assert!(merge(&[]).status.success());
    let o = merge(&[]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert!(merge(&["--force"]).status.success());
}

#[test]
fn towns_resolve_without_shadowing_and_duplicates_are_refused() {
    let dir = scratch("robust-towns");
    let twice = protocol(&dir, "twice", "\"town-a\", \"town-a\"");
    let o = evaluate(&twice, &dir.join("twice"), &[]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("appears twice"), "{}", stderr(&o));
    // A built-in name beside a map file of the same stem is a duplicate too.
    std::fs::copy(
        root().join("scenarios/towns/town-b.xodr"),
        dir.join("town-a.xodr"),
    )
    .unwrap();
    let clash = protocol(&dir, "clash", "\"town-a\", \"town-a.xodr\"");
    let o = evaluate(&clash, &dir.join("clash"), &[]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    // A file called `town-a` in the working directory does not shadow the built-in town.
    std::fs::write(dir.join("town-a"), b"not a map").unwrap();
    let one = protocol(&dir, "one", "\"town-a\"");
    let o = Command::new(env!("CARGO_BIN_EXE_roadtest"))
        .current_dir(&dir)
        .args(["evaluate", "--protocol", one.to_str().unwrap()])
        .args(["--policy", "expert", "--out", "shadow"])
        .args(["--scenarios", root().join("scenarios").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn gates_cannot_pass_on_nan_and_jobs_are_capped() {
    let dir = scratch("robust-gates");
    let p = protocol(&dir, "one", "\"town-a\"");
    let o = evaluate(
        &p,
        &dir.join("a"),
        &["--fail-under", "route_completion=nan"],
    );
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    let o = evaluate(&p, &dir.join("b"), &["--fail-under", "recovery_rate=0.5"]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("produces no recovery_rate"),
        "{}",
        stderr(&o)
    );
    let o = evaluate(&p, &dir.join("c"), &["--jobs", "100000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("capped at 1"), "{}", stderr(&o));
}

#[test]
fn absurd_map_geometry_is_refused_naming_the_road() {
    let dir = scratch("robust-geometry");
    let text = std::fs::read_to_string(root().join("scenarios/towns/town-a.xodr")).unwrap();
    let far = dir.join("far.xodr");
    std::fs::write(&far, text.replacen("x=\"12.000000\"", "x=\"1e30\"", 1)).unwrap();
    let o = roadtest(&["towns", "check", far.to_str().unwrap()]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("far.xodr") && stderr(&o).contains("road "),
        "{}",
        stderr(&o)
    );
    let p = protocol(&dir, "far", "\"far.xodr\"");
    let o = evaluate(&p, &dir.join("run"), &[]);
    assert_eq!(code(&o), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}

#[test]
fn names_that_need_quoting_survive_and_run_names_stay_inside_runs() {
    let dir = scratch("robust-names");
    let p = protocol(&dir, "quoted", "\"town-a\"");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("name = \"quoted\"", "name = \"../../a,b\"");
    std::fs::write(&p, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_roadtest"))
        .current_dir(&dir)
        .args([
            "evaluate",
            "--protocol",
            p.to_str().unwrap(),
            "--policy",
            "expert",
        ])
        .args(["--scenarios", root().join("scenarios").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 1, "the run went into runs/: {runs:?}");
    let episodes = std::fs::read_to_string(runs[0].join("episodes.csv")).unwrap();
    let records = bench_core::eval::parse_episodes_csv(&episodes, "episodes.csv").unwrap();
    assert_eq!(records[0].protocol, "../../a,b", "quoted, not split");
    let summary = std::fs::read_to_string(runs[0].join("summary.csv")).unwrap();
    assert!(summary.contains("\"../../a,b\""), "{summary}");
}

/// A protocol file named with a combining accent (as macOS writes "café") and an emoji:
/// its run.toml is TOML, so the run resumes and compares with itself.
#[test]
fn a_run_of_a_hostile_name_resumes_and_compares() {
    let dir = scratch("robust-hostile");
    let name = "cafe\u{301}-\u{1F697}";
    let p = protocol(&dir, name, "\"town-a\"");
    let out = dir.join("run");
    let o = evaluate(&p, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(out.join("run.toml")).unwrap();
    assert!(text.parse::<toml::Table>().is_ok(), "{text}");
    let o = evaluate(&p, &out, &["--resume"]);
    assert!(o.status.success(), "resume: {}", stderr(&o));
    let o = Command::new(env!("CARGO_BIN_EXE_roadtest"))
        .args(["compare", out.to_str().unwrap(), out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "compare: {}", stderr(&o));
}
