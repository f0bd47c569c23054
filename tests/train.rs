//! End-to-end tests of `roadtest train`: a tiny model trains on a small real collection,
//! exports an ONNX file that the evaluation engine runs with the trainer's outputs (the
//! parity check fails the command above 1e-5), and writes its metrics, curve and model
//! card; bad configurations, a missing dataset and an empty split are clear errors.

mod common;

use common::{roadtest, scratch, stderr, stdout};

#[test]
fn a_tiny_model_trains_exports_with_parity_and_drives_an_episode() {
    let data = scratch("train-data");
    let out = scratch("train-out");
    let bundle = scratch("train-bundle");
    let o = roadtest(&[
        "collect",
        "--towns",
        "town-a",
        "--frames",
        "80",
        "--retries",
        "2",
        "--max-spawns",
        "4",
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let train = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--config",
            "tests/data/tiny-train.toml",
            "--dataset",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        roadtest(&args)
    };
    let o = train(
        &out,
        &[
            "--export",
            bundle.to_str().unwrap(),
            "--parity-windows",
            "8",
        ],
    );
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("export parity max |diff|"), "{text}");
    // A second run into the same --out is refused unless told.
    let again_refused = train(&out, &[]);
    assert_eq!(
        again_refused.status.code(),
        Some(2),
        "{}",
        stderr(&again_refused)
    );
    assert!(stderr(&again_refused).contains("--force"));
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let lines: Vec<&str> = metrics.lines().collect();
    assert_eq!(lines[0], training::history::HISTORY_COLUMNS);
    assert_eq!(lines.len(), 3, "evaluated at steps 2 and 4: {metrics}");
    assert!(text.contains("split form"), "{text}");
    for f in [
        "policy.onnx",
        "encoder.onnx",
        "head.onnx",
        "policy.toml",
        "model_card.md",
        "offline.csv",
        "curve.png",
        "curve.svg",
    ] {
        assert!(bundle.join(f).is_file(), "{f} exported");
    }
    assert!(out.join("checkpoints/step_000002.bpk").is_file());
    let card = std::fs::read_to_string(bundle.join("model_card.md")).unwrap();
    assert!(card.contains("max |trainer - engine|"), "{card}");
    // Epochs are passes over the training windows (4 steps of 16 here), not epochs
    // completed, which a run that stops short of a pass would call 0.
    let train_windows: f64 = card
        .split("`: train ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the card names its training windows: {card}"));
    let epochs = format!("{:.2} epochs.", 64.0 / train_windows);
    assert!(card.contains(&epochs), "{epochs} in {card}");
    let offline = std::fs::read_to_string(bundle.join("offline.csv")).unwrap();
    assert!(offline.contains("\nr2_dataset,"), "{offline}");

    // The exported policy runs closed-loop through the evaluation engine.
    let run = scratch("train-eval");
    let o = roadtest(&[
        "evaluate",
        "--protocol",
        "tests/data/mini-routes.toml",
        "--policy",
        bundle.join("policy.toml").to_str().unwrap(),
        "--engine",
        "tract",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let episodes = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    assert!(episodes.lines().count() > 1, "{episodes}");
    assert!(!episodes.contains("policy-failure"), "{episodes}");
    let toml = std::fs::read_to_string(run.join("run.toml")).unwrap();
    assert!(
        toml.contains("engine = \"tract/split\""),
        "the split form runs: {toml}"
    );

    // The same config and data give the same weights: the exported files are equal.
    let again = scratch("train-out-again");
    let o = train(&again, &["--parity-windows", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let losses = |dir: &std::path::Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        // Drop the two timing columns.
        text.lines()
            .map(|l| l.rsplitn(3, ',').nth(2).unwrap().to_string())
            .collect()
    };
    assert_eq!(losses(&out), losses(&again), "same seed, same losses");
    // Checkpoints carry burn's random parameter ids; the exported weights must match.
    assert_eq!(
        std::fs::read(out.join("policy.onnx")).unwrap(),
        std::fs::read(again.join("policy.onnx")).unwrap(),
        "same seed, same weights"
    );

    // `bench train --dataset` measures the real path beside the synthetic one.
    let o = roadtest(&[
        "bench",
        "train",
        "--config",
        "tests/data/tiny-train.toml",
        "--batch",
        "8",
        "--steps",
        "1",
        "--dataset",
        data.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("on --dataset") && stdout(&o).contains("recordings loaded"),
        "{}",
        stdout(&o)
    );

    // Killed after step 1 (between checkpoints), then resumed: the same losses and the same
    // weights as the uninterrupted run.
    let resumed = scratch("train-out-resumed");
    let o = train(
        &resumed,
        &["--parity-windows", "2", "--stop-after-step", "1"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("stopped after step 1"),
        "{}",
        stderr(&o)
    );
    assert!(resumed.join("checkpoints/step_000001.state.toml").is_file());
    let o = train(&resumed, &["--parity-windows", "2", "--resume"]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    assert!(
        stdout(&o).contains("resumed from the checkpoint of step 1"),
        "{}",
        stdout(&o)
    );
    assert_eq!(losses(&out), losses(&resumed), "resumed, same losses");
    assert_eq!(
        std::fs::read(out.join("policy.onnx")).unwrap(),
        std::fs::read(resumed.join("policy.onnx")).unwrap(),
        "resumed, same weights"
    );
    // A checkpoint of another configuration is refused, not silently continued.
    let other = std::fs::read_to_string("tests/data/tiny-train.toml")
        .unwrap()
        .replace("learning_rate = 3e-3", "learning_rate = 1e-3");
    let other_cfg = resumed.join("other.toml");
    std::fs::write(&other_cfg, other).unwrap();
    let o = roadtest(&[
        "train",
        "--config",
        other_cfg.to_str().unwrap(),
        "--dataset",
        data.to_str().unwrap(),
        "--out",
        resumed.to_str().unwrap(),
        "--resume",
    ]);
    assert_ne!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains("another configuration"),
        "{}",
        stderr(&o)
    );

    // A missing dataset and an empty split are errors that say what to do.
    let o = roadtest(&[
        "train",
        "--config",
        "tests/data/tiny-train.toml",
        "--dataset",
        "/nonexistent/dataset",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("manifest.csv") && stderr(&o).contains("roadtest collect"),
        "{}",
        stderr(&o)
    );
    let cfg = scratch("train-empty-split");
    std::fs::create_dir_all(&cfg).unwrap();
    let text = std::fs::read_to_string("tests/data/tiny-train.toml")
        .unwrap()
        .replace(
            "split = \"per-recording\"",
            "split = \"held-out-route\"\nval_share = 0.0001",
        );
    std::fs::write(cfg.join("held-out.toml"), text).unwrap();
    let o = roadtest(&[
        "train",
        "--config",
        cfg.join("held-out.toml").to_str().unwrap(),
        "--dataset",
        data.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no validation windows"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_configs_name_the_file_and_key() {
    let dir = scratch("train-bad-config");
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string("tests/data/tiny-train.toml").unwrap();
    for (name, text, want) in [
        (
            "unknown-key.toml",
            good.replace("run = 8", "run = 8\nmomentum = 0.9"),
            "momentum",
        ),
        (
            "zero-steps.toml",
            good.replace("steps = 4", "steps = 0"),
            "train.steps",
        ),
        (
            "no-inputs.toml",
            good.replace(
                "rgb = true\nlidar = true\nwaypoints = true\ntelemetry = true\nroute = true\ncommand = true",
                "rgb = false\nlidar = false\nwaypoints = false\ntelemetry = false\nroute = false\ncommand = false",
            ),
            "every input",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let o = roadtest(&["train", "--config", path.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(name) && e.contains(want), "{name}: {e}");
    }
}
