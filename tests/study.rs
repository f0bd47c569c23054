//! End-to-end tests of `roadtest study`: a tiny study (two cells, a tiny model, a micro
//! protocol under a perturbation) runs, is interrupted mid-cell and resumes without
//! retraining its finished cell, and its report joins the cells; a second study on the
//! same data copies the model of a cell it shares instead of training it; `--cell` slices cover
//! every cell once; a bad axis key is exit 2 naming the key.

mod common;

use common::{roadtest, scratch, stderr, stdout};

fn tiny_study(dir: &std::path::Path) -> std::path::PathBuf {
    let text = r#"
[study]
name = "tiny"
description = "two training seeds of a tiny model"
base = "tests/data/tiny-train.toml"
protocols = ["tests/data/micro-routes.toml"]
training_seeds = [1, 2]

[train]
steps = 4

[collections.small]
towns = ["town-a"]
frames = 80
retries = 2
max_spawns = 3

[perturbs.lag]
route_lag_frames = 2

[axes]
perturb = ["none", "lag"]
"#;
    let path = dir.join("tiny.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_tiny_study_runs_resumes_mid_cell_and_reports() {
    let dir = scratch("study-tiny");
    let file = tiny_study(&dir);
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "study",
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "1",
            "--engine",
            "tract",
        ];
        args.extend_from_slice(extra);
        roadtest(&args)
    };
    // The first slice of two: cell 0 only.
    let o = run(&["--cell", "0/2"]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let cells = out.join("cells");
    let first = cells.join("small-all-seed1");
    assert!(first.join("cell.toml").is_file(), "{}", stdout(&o));
    assert!(!cells.join("small-all-seed2").exists());
    let weights = std::fs::read(first.join("policy/policy.onnx")).unwrap();
    let modified = std::fs::metadata(first.join("policy/policy.onnx"))
        .unwrap()
        .modified()
        .unwrap();
    // The perturbed protocol is its own, renamed.
    let lagged = std::fs::read_to_string(out.join("protocols/micro-routes@lag.toml")).unwrap();
    assert!(
        lagged.contains("route_lag_frames = 2") && lagged.contains("micro-routes@lag"),
        "{lagged}"
    );
    assert!(first.join("eval/micro-routes@lag/episodes.csv").is_file());

    // The whole study, interrupted in cell 1's training after step 2.
    let o = run(&["--stop-after-step", "2"]);
    assert!(!o.status.success(), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("cell small-all-seed1 (1/2): done already"),
        "{}",
        stdout(&o)
    );
    let second = cells.join("small-all-seed2");
    assert!(second.join("train/checkpoints/step_000002.bpk").is_file());
    assert!(!second.join("cell.toml").exists());
    // `study plan` says where each cell stands.
    let o = roadtest(&[
        "study",
        "plan",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let plan = stdout(&o);
    assert!(plan.contains("small-all-seed1  done"), "{plan}");
    assert!(
        plan.contains("small-all-seed2  training: checkpoint of step 2 of 4"),
        "{plan}"
    );
    assert!(plan.contains("1 of 2 cells done"), "{plan}");

    // Resumed: cell 0 untouched, cell 1 continues from its checkpoint.
    let o = run(&[]);
    let text = stdout(&o);
    assert!(o.status.success(), "{text}\n{}", stderr(&o));
    assert!(text.contains("done already"), "{text}");
    assert!(
        text.contains("resumed from the checkpoint of step 2"),
        "{text}"
    );
    assert!(text.contains("1 of 2 cells ran now"), "{text}");
    assert_eq!(
        std::fs::read(first.join("policy/policy.onnx")).unwrap(),
        weights
    );
    let again = std::fs::metadata(first.join("policy/policy.onnx"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(modified, again, "the finished cell was not retrained");
    // The two seeds' configs differ only in the seed.
    let cfg = |c: &std::path::Path| std::fs::read_to_string(c.join("train.toml")).unwrap();
    assert!(cfg(&first).contains("seed = 1") && cfg(&second).contains("seed = 2"));

    // The report: one row per cell, evaluation and metric; one per setting.
    let report = out.join("report");
    let cells_csv = std::fs::read_to_string(report.join("cells.csv")).unwrap();
    let metrics = bench_core::eval::METRICS.len();
    assert_eq!(
        cells_csv.lines().count(),
        1 + 2 * 2 * metrics,
        "{cells_csv}"
    );
    assert!(
        cells_csv.contains(",micro-routes@lag,route_completion,"),
        "{cells_csv}"
    );
    let settings = std::fs::read_to_string(report.join("settings.csv")).unwrap();
    let rc: Vec<&str> = settings
        .lines()
        .filter(|l| l.contains(",micro-routes,route_completion,"))
        .collect();
    assert_eq!(rc.len(), 1, "{settings}");
    assert!(
        rc[0].ends_with(",2,2"),
        "two training seeds, one episode each: {}",
        rc[0]
    );
    // The perturbation's effect, paired against the protocol as it is: a table of its
    // own in report.md, a CSV row per headline metric and a heat map.
    let effects = std::fs::read_to_string(report.join("perturb_effects.csv")).unwrap();
    assert!(
        effects.starts_with("study,setting,evaluation,perturb,metric,effect,lo,hi,training_seeds,clusters_changed,clusters\n"),
        "{effects}"
    );
    let row: Vec<&str> = effects
        .lines()
        .filter(|l| l.starts_with("tiny,small-all,micro-routes,lag,route_completion,"))
        .collect();
    assert_eq!(row.len(), 1, "{effects}");
    // Two training seeds, one episode (one cluster) each.
    let f: Vec<&str> = row[0].split(',').collect();
    assert_eq!((f[8], f[10]), ("2", "2"), "{}", row[0]);
    assert!(f[9].parse::<usize>().unwrap() <= 2, "{}", row[0]);
    let (effect, lo, hi): (f64, f64, f64) = (
        f[5].parse().unwrap(),
        f[6].parse().unwrap(),
        f[7].parse().unwrap(),
    );
    assert!(
        lo <= effect && effect <= hi && (-1.0..=1.0).contains(&effect),
        "{}",
        row[0]
    );
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("micro-routes: route_completion"), "{md}");
    assert!(!md.contains("micro-routes@lag: route_completion"), "{md}");
    assert!(
        report
            .join("perturb-micro-routes-route_completion.png")
            .is_file()
    );
    // A re-run has nothing to do and says so.
    let o = run(&[]);
    assert!(
        stdout(&o).contains("0 of 2 cells ran now"),
        "{}",
        stdout(&o)
    );

    // A second study beside it, on the first one's collection: seed 2's training is
    // the first study's, so its model is copied; seed 3's is new and trains.
    let again = dir.join("again.toml");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("name = \"tiny\"", "name = \"again\"")
        .replace("training_seeds = [1, 2]", "training_seeds = [2, 3]")
        .replace(
            "[collections.small]",
            &format!(
                "[collections.small]\ndataset = {:?}",
                out.join("collections/small").display().to_string()
            ),
        )
        .replace("perturb = [\"none\", \"lag\"]", "perturb = [\"none\"]");
    std::fs::write(&again, text).unwrap();
    let run_again = |to: &str, extra: &[&str]| {
        let to = dir.join(to);
        let mut args = vec![
            "study",
            "run",
            again.to_str().unwrap(),
            "--out",
            to.to_str().unwrap(),
            "--jobs",
            "1",
            "--engine",
            "tract",
        ];
        args.extend_from_slice(extra);
        (roadtest(&args), to)
    };
    let (o, out2) = run_again("out2", &[]);
    let text = stdout(&o);
    assert!(o.status.success(), "{text}\n{}", stderr(&o));
    assert_eq!(text.matches("model: copied from").count(), 1, "{text}");
    let copied = out2.join("cells/small-all-seed2");
    let onnx = |c: &std::path::Path| std::fs::read(c.join("policy/policy.onnx")).unwrap();
    assert!(onnx(&copied) == onnx(&second), "the first study's model");
    assert!(!copied.join("train").exists(), "not trained again");
    let marker = |c: &std::path::Path| std::fs::read_to_string(c.join("cell.toml")).unwrap();
    assert!(
        marker(&copied).contains("model = \"copied from "),
        "{}",
        marker(&copied)
    );
    let trained = out2.join("cells/small-all-seed3");
    assert!(trained.join("train").is_dir());
    assert!(marker(&trained).contains("model = \"trained in this cell\""));
    // --no-reuse trains it anyway, to a model that drives the same episodes to the byte
    // (training is reproducible, which is why a copy may stand in; the files themselves
    // differ in the provenance they embed and burn's random parameter ids).
    let (o, out3) = run_again("out3", &["--cell", "0/2", "--no-reuse"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stdout(&o).contains("model: copied"), "{}", stdout(&o));
    let retrained = out3.join("cells/small-all-seed2");
    assert!(retrained.join("train").is_dir());
    let read = |c: &std::path::Path, f: &str| std::fs::read(c.join(f)).unwrap();
    for f in ["policy/offline.csv", "eval/micro-routes/episodes.csv"] {
        assert!(
            read(&retrained, f) == read(&second, f),
            "retrained: {f} differs"
        );
    }
}

#[test]
fn cell_slices_cover_every_cell_once_and_bad_axes_are_exit_2() {
    let dir = scratch("study-plan");
    let file = dir.join("grid.toml");
    let text = std::fs::read_to_string(tiny_study(&dir))
        .unwrap()
        .replace("[axes]", "[axes]\nminutes = [1, 2, 4]");
    std::fs::write(&file, &text).unwrap();
    let plan = |extra: &[&str]| {
        let mut args = vec!["study", "plan", file.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = roadtest(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        stdout(&o)
            .lines()
            .skip(1)
            .filter(|l| !l.ends_with("cells done"))
            .map(|l| l.split_whitespace().nth(1).unwrap().to_string())
            .collect::<Vec<_>>()
    };
    let all = plan(&[]);
    assert_eq!(all.len(), 6, "3 minutes x 2 seeds: {all:?}");
    for n in [1, 2, 4, 7] {
        let mut joined: Vec<String> = (0..n)
            .flat_map(|i| plan(&["--cell", &format!("{i}/{n}")]))
            .collect();
        joined.sort();
        let mut expected = all.clone();
        expected.sort();
        assert_eq!(joined, expected, "{n} slices");
    }
    std::fs::write(&file, text.replace("[axes]", "[axes]\ncolour = [\"red\"]")).unwrap();
    let o = roadtest(&["study", "run", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("unknown field `colour`"),
        "{}",
        stderr(&o)
    );
    // A perturbation key the protocol does not know stops the study before it trains.
    std::fs::write(
        &file,
        text.replace("route_lag_frames = 2", "route_lag_frames = 99"),
    )
    .unwrap();
    let o = roadtest(&[
        "study",
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("perturb.route_lag_frames"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("o/cells").exists(), "nothing ran");
}

#[test]
fn the_committed_study_reports_rederive_from_their_cells() {
    let studies = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("results/studies");
    let mut checked = 0;
    for entry in std::fs::read_dir(&studies).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.join("study.toml").is_file() {
            continue;
        }
        let to = scratch(&format!(
            "study-rederive-{}",
            dir.file_name().unwrap().to_string_lossy()
        ));
        let o = roadtest(&[
            "study",
            "report",
            dir.join("study.toml").to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--to",
            to.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        for f in [
            "cells.csv",
            "settings.csv",
            "power_law.csv",
            "perturb_effects.csv",
            "differences.csv",
            "report.md",
            "report.html",
        ] {
            let committed = dir.join("report").join(f);
            if committed.is_file() {
                assert!(
                    std::fs::read(&committed).unwrap() == std::fs::read(to.join(f)).unwrap(),
                    "{}: {f} re-derives",
                    dir.display()
                );
            }
        }
        checked += 1;
    }
    assert!(checked >= 1, "a study report is committed");
}
