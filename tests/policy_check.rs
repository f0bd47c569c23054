//! `roadtest policy check`: the committed reference cases (made by onnxruntime in
//! `policies/examples/reference_cases.py`) reproduce on every engine (exit 0); a model
//! whose input the contract does not know is exit 2 naming it; an expected action the
//! engines do not reproduce is exit 1; a case of the wrong shape is exit 2 naming the file.

mod common;

use common::{roadtest, scratch, stderr, stdout};
use std::path::{Path, PathBuf};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/examples")
}

/// `--case` for each input and `--expect` of the committed tiny cases, `action` from `action`.
fn case_args(action: &Path) -> Vec<String> {
    let cases = examples().join("tiny_cases");
    let mut args = Vec::new();
    for name in ["rgb", "lidar", "telemetry", "waypoints"] {
        args.push("--case".to_string());
        args.push(format!(
            "{name}={}",
            cases.join(format!("{name}.npy")).display()
        ));
    }
    args.push("--expect".into());
    args.push(format!("action={}", action.display()));
    args
}

fn check(model: &Path, extra: &[String]) -> std::process::Output {
    let mut args = vec![
        "policy".to_string(),
        "check".into(),
        model.display().to_string(),
        "--observations".into(),
        "3".into(),
        "--calls".into(),
        "5".into(),
    ];
    args.extend_from_slice(extra);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    roadtest(&refs)
}

#[test]
fn the_tiny_model_reproduces_its_reference_cases() {
    let expected = examples().join("tiny_cases/action.npy");
    let out = check(&examples().join("tiny.onnx"), &case_args(&expected));
    let text = stdout(&out);
    assert_eq!(out.status.code(), Some(0), "{text}\n{}", stderr(&out));
    for words in [
        "contract  roadtest.obs.v2 (history K = 5; a bare .onnx",
        "\"telemetry\"  <- contract `telemetry` [B, 5, 5]",
        "reference cases: 2 rows",
        "verdict: fits the contract and reproduces the reference cases",
    ] {
        assert!(text.contains(words), "{words:?} missing:\n{text}");
    }
    let reproduced = text.lines().filter(|l| l.contains("reproduced")).count();
    assert!(reproduced >= 1, "{text}");
    // With ONNX Runtime present (CI installs it), both engines run and are compared.
    if std::env::var_os("ORT_DYLIB_PATH").is_some() {
        assert!(text.contains("max |tract - onnxruntime|"), "{text}");
        assert_eq!(reproduced, 2, "{text}");
    }
}

#[test]
fn an_input_the_contract_does_not_know_is_exit_2_naming_it() {
    // The same model with its `telemetry` input renamed (every occurrence, so the graph
    // stays valid).
    let mut out_bytes = std::fs::read(examples().join("tiny.onnx")).unwrap();
    let (from, to) = (b"telemetry", b"telemetrx");
    let mut i = 0;
    while i + from.len() <= out_bytes.len() {
        if &out_bytes[i..i + from.len()] == from {
            out_bytes[i..i + from.len()].copy_from_slice(to);
        }
        i += 1;
    }
    let dir = scratch("policy-check-wrong-name");
    let model = dir.join("wrong.onnx");
    std::fs::write(&model, out_bytes).unwrap();
    let out = check(&model, &[]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("\"telemetrx\"") && err.contains("no contract input"),
        "{err}"
    );
}

#[test]
fn an_expected_action_the_engines_do_not_reproduce_is_exit_1() {
    let dir = scratch("policy-check-differs");
    let expected = policies::npy::read(&examples().join("tiny_cases/action.npy")).unwrap();
    let mut off = expected.clone();
    off.data[2] += 0.01; // row 0's steer
    let file = dir.join("action.npy");
    std::fs::write(&file, policies::npy::to_bytes(&off)).unwrap();
    let out = check(&examples().join("tiny.onnx"), &case_args(&file));
    let text = stdout(&out);
    assert_eq!(out.status.code(), Some(1), "{text}\n{}", stderr(&out));
    assert!(
        text.contains("DIFFERS") && text.contains("verdict: FAILS"),
        "{text}"
    );
}

#[test]
fn a_case_of_the_wrong_shape_is_exit_2_naming_the_file() {
    let dir = scratch("policy-check-shape");
    let file = dir.join("action.npy");
    let one = policies::npy::Array {
        shape: vec![1, 3],
        data: vec![0.0; 3],
    };
    std::fs::write(&file, policies::npy::to_bytes(&one)).unwrap();
    let out = check(&examples().join("tiny.onnx"), &case_args(&file));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("action.npy") && err.contains("expected [2, 3]"),
        "{err}"
    );
}

#[test]
fn a_non_finite_expected_action_or_an_unbounded_argument_is_exit_2() {
    let dir = scratch("policy-check-nan");
    let file = dir.join("action.npy");
    let nan = policies::npy::Array {
        shape: vec![2, 3],
        data: vec![f32::NAN; 6],
    };
    std::fs::write(&file, policies::npy::to_bytes(&nan)).unwrap();
    let out = check(&examples().join("tiny.onnx"), &case_args(&file));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("action.npy") && err.contains("must be finite"),
        "{err}"
    );
    for (flag, value) in [
        ("--calls", "18446744073709551615"),
        ("--observations", "100000000"),
        ("--atol", "nan"),
    ] {
        let model = examples().join("tiny.onnx").display().to_string();
        let out = roadtest(&["policy", "check", &model, flag, value]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(
            err.contains(flag) && !err.contains("more than once"),
            "{err}"
        );
    }
}

#[test]
fn policy_split_writes_the_split_form_declares_it_and_evaluate_runs_it() {
    let dir = scratch("policy-split");
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/bundled-v1");
    std::fs::copy(bundled.join("policy.onnx"), dir.join("policy.onnx")).unwrap();
    // The manifest as the exporter of its day wrote it, without [split].
    let text = std::fs::read_to_string(bundled.join("policy.toml")).unwrap();
    let head = &text[..text
        .find("\n# Written by `roadtest policy split`")
        .unwrap_or(text.len())];
    assert!(!head.contains("[split]"));
    let manifest = dir.join("policy.toml");
    std::fs::write(&manifest, head).unwrap();
    let o = roadtest(&[
        "policy",
        "split",
        manifest.to_str().unwrap(),
        "--steps",
        "30",
    ]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains(": equal"), "{}", stdout(&o));
    assert!(dir.join("encoder.onnx").is_file() && dir.join("head.onnx").is_file());
    let declared = std::fs::read_to_string(&manifest).unwrap();
    assert!(
        declared.contains("[split]\nencoder = \"encoder.onnx\""),
        "{declared}"
    );

    let run = dir.join("run");
    let o = roadtest(&[
        "evaluate",
        "--protocol",
        "tests/data/mini-routes.toml",
        "--policy",
        manifest.to_str().unwrap(),
        "--engine",
        "tract",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let toml = std::fs::read_to_string(run.join("run.toml")).unwrap();
    assert!(toml.contains("engine = \"tract/split\""), "{toml}");
}

#[test]
fn a_model_roadtest_did_not_export_cannot_be_split_exit_2() {
    let dir = scratch("policy-split-foreign");
    std::fs::copy(examples().join("tiny.onnx"), dir.join("tiny.onnx")).unwrap();
    let manifest = dir.join("policy.toml");
    std::fs::write(
        &manifest,
        "[policy]\nname = \"tiny\"\nmodel = \"tiny.onnx\"\ncontract = \"roadtest.obs.v2\"\n",
    )
    .unwrap();
    let o = roadtest(&["policy", "split", manifest.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("tiny.onnx") && stderr(&o).contains("only those can be split"),
        "{}",
        stderr(&o)
    );
}
