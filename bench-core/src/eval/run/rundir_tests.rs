//! Tests of the run directory: resume checks, identity, the files a run writes.

use super::*;

#[test]
fn run_names_are_one_safe_path_component() {
    assert_eq!(
        path_safe("recovery-compact-20261215"),
        "recovery-compact-20261215"
    );
    assert_eq!(path_safe("../../x"), "___x");
    assert!(!path_safe("/tmp/x").contains('/'));
    assert!(!path_safe("..hidden").starts_with('.'));
    let dir = default_dir("recovery", "../me");
    assert_eq!(dir.components().count(), 2, "{}", dir.display());
}

fn id() -> RunIdentity {
    RunIdentity {
        suite_version: "0.1.0".into(),
        contract: "roadtest.obs.v1".into(),
        protocol_name: "p".into(),
        protocol_file: "/a/p.toml".into(),
        protocol_sha256: "aa".into(),
        policy_name: "x".into(),
        policy_sha256: "bb".into(),
        engine: "tract".into(),
        kernels: "exact".into(),
        degrade: String::new(),
        vehicle_sha256: "cc".into(),
        maps: vec![
            ("town-b".into(), "01".into()),
            ("town-a".into(), "02".into()),
        ],
        episodes_total: 4,
        knows_route: true,
    }
}

#[test]
fn identities_differ_by_what_shapes_a_result_not_by_the_file_path() {
    let a = id();
    let mut b = id();
    b.protocol_file = "/elsewhere/p.toml".into();
    b.maps.reverse();
    assert!(
        a.differences(&b).is_empty(),
        "path and map order do not count"
    );
    b.engine = "onnxruntime".into();
    b.maps[0].1 = "ff".into();
    let d = a.differences(&b).join("; ");
    assert!(d.contains("engine (tract vs onnxruntime)"), "{d}");
    assert!(d.contains("map town-a (02 vs ff)"), "{d}");
}

#[test]
fn a_run_directory_has_one_writer() {
    let dir = std::env::temp_dir().join(format!("roadtest-lock-{}", std::process::id()));
    create(&dir).unwrap();
    let held = lock(&dir).unwrap();
    let e = lock(&dir).unwrap_err().to_string();
    assert!(e.contains("another roadtest process"), "{e}");
    drop(held);
    assert!(lock(&dir).is_ok(), "free again once the first is done");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_toml_is_toml_whatever_the_names() {
    let dir = std::env::temp_dir().join(format!("roadtest-names-{}", std::process::id()));
    create(&dir).unwrap();
    let mut id = id();
    id.protocol_name = "cafe\u{301}".into();
    id.policy_name = "\u{1F697} \"fast\" \\ one".into();
    id.protocol_file = "/tmp/esc\u{1b}[0m/nul\0.toml".into();
    id.maps[0].0 = "town b\u{7}".into();
    let towns = vec!["town b\u{7}".to_string(), "town-a".into()];
    write_run_toml(
        &dir,
        &Provenance {
            id: &id,
            shard: (1, 3),
            episodes_in_shard: 2,
            jobs: 1,
            seeds: &[0, 1],
            towns: &towns,
            policy_spec: "p\nq.onnx",
            git_revision: "abc",
            note: Some("a \"note\""),
        },
    )
    .unwrap();
    let (back, shard) = read_run_toml(&dir).unwrap();
    assert_eq!(back, id, "every field reads back as written");
    assert_eq!(shard, "1/3");
    let _ = std::fs::remove_dir_all(&dir);
}
