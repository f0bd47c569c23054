//! End-to-end tests of contract v2 from the command line: a free drive never counts a
//! deviation and reports km per intervention; a policy that is not told its route is
//! warned about on a route protocol (and its run file says so) while the route-aware
//! bundled policy is not; the v1 policy still runs; a dataset from before format v2 is
//! refused with the command that makes a new one.

mod common;

use common::{roadtest, scratch, stderr, stdout};

#[test]
fn free_drive_reports_km_per_intervention_and_never_a_deviation() {
    let out = scratch("free-drive");
    let o = common::evaluate_expert("tests/data/mini-free-drive.toml", &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = stdout(&o);
    assert!(
        table.contains("km per intervention") && table.contains("hours"),
        "{table}"
    );
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        summary
            .lines()
            .next()
            .unwrap()
            .contains(",km_per_intervention,")
    );
    let episodes = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(episodes.as_bytes());
    let header = rows.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let mut n = 0;
    for row in rows.records() {
        let row = row.unwrap();
        assert_eq!(&row[col("interventions_deviation")], "0");
        assert_eq!(
            &row[col("outcome")],
            "completed",
            "a free drive drives its time"
        );
        let km: f64 = row[col("distance_km")].parse().unwrap();
        assert!(km > 0.1, "{km}");
        n += 1;
    }
    assert_eq!(n, 2);
    let run = std::fs::read_to_string(out.join("run.toml")).unwrap();
    assert!(
        run.contains("knows_route = true") && !run.contains("note ="),
        "{run}"
    );
}

#[test]
fn a_route_blind_policy_is_warned_about_and_recorded_the_route_aware_one_is_not() {
    for (policy, blind) in [("bundled-v1", true), ("bundled", false)] {
        let out = scratch(&format!("blind-{policy}"));
        let o = roadtest(&[
            "evaluate",
            "--protocol",
            "tests/data/micro-routes.toml",
            "--policy",
            policy,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{policy}: {}", stderr(&o));
        let warned = stderr(&o).contains("neither `route` nor `command`");
        assert_eq!(warned, blind, "{policy}: {}", stderr(&o));
        let run = std::fs::read_to_string(out.join("run.toml")).unwrap();
        assert_eq!(run.contains("knows_route = false"), blind, "{run}");
        assert_eq!(
            run.contains("note = \"the policy takes neither"),
            blind,
            "{run}"
        );
        assert!(
            run.contains("observation_contract = \"roadtest.obs.v2\""),
            "{run}"
        );
    }
}

#[test]
fn a_dataset_from_before_format_v2_is_refused_with_the_fix() {
    let old = scratch("old-dataset");
    std::fs::write(
        old.join("manifest.csv"),
        format!("{}\n", training::dataset::MANIFEST_COLUMNS),
    )
    .unwrap();
    let o = roadtest(&[
        "train",
        "--config",
        "tests/data/tiny-train.toml",
        "--dataset",
        old.to_str().unwrap(),
        "--out",
        scratch("old-dataset-train").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("predates") && e.contains("roadtest collect --out"),
        "{e}"
    );
    // `collect --resume` into it is refused the same way rather than mixing formats.
    let o = roadtest(&["collect", "--resume", "--out", old.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("predates"), "{}", stderr(&o));
}
