//! End-to-end tests of `roadtest collect`: the dataset is the same bytes for any number of
//! workers, quotas hold, a resumed collection keeps what it had, bad input is exit 2.

mod common;

use common::{roadtest, scratch};
use std::path::Path;
use std::process::Output;

fn collect(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "collect",
        "--towns",
        "town-b",
        "--frames",
        "60",
        "--retries",
        "2",
        "--max-spawns",
        "6",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    roadtest(&args)
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.join("recordings"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn collections_are_deterministic_resumable_and_respect_quotas() {
    let (a, b, q) = (
        scratch("collect-a"),
        scratch("collect-b"),
        scratch("collect-q"),
    );
    let out = collect(&a, &["--jobs", "2"]);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("captures L / S / R") && stdout.contains("windows L / S / R"),
        "{stdout}"
    );
    assert!(collect(&b, &["--jobs", "1"]).status.success());
    let (fa, fb) = (files(&a), files(&b));
    assert!(fa.len() >= 2, "some captures verified: {}", fa.len());
    assert!(fa == fb, "the same dataset bytes for --jobs 1 and 2");
    assert_eq!(
        std::fs::read(a.join("manifest.csv")).unwrap(),
        std::fs::read(b.join("manifest.csv")).unwrap()
    );
    let manifest = std::fs::read_to_string(a.join("manifest.csv")).unwrap();
    for row in manifest.lines().skip(1) {
        assert!(
            row.starts_with("town-b_") && row.contains(",town-b,"),
            "map tag on every row: {row}"
        );
    }
    // Without --resume an existing collection is refused; with it, nothing is lost.
    let refused = collect(&a, &[]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(collect(&a, &["--resume"]).status.success());
    assert!(files(&a) == fa);
    // A recording truncated on disk is not kept on resume: it is collected again, to the
    // same bytes.
    let victim = std::fs::read_dir(a.join("recordings"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .unwrap();
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    assert!(collect(&a, &["--resume"]).status.success());
    assert!(files(&a) == fa, "the damaged recording was collected again");
    // A quota of one capture per maneuver.
    assert!(collect(&q, &["--quota", "1"]).status.success());
    let rows = std::fs::read_to_string(q.join("manifest.csv")).unwrap();
    for m in ["left", "straight", "right"] {
        let n = rows
            .lines()
            .skip(1)
            .filter(|r| r.split(',').nth(5) == Some(m))
            .count();
        assert!(n <= 1, "{m}: {n} captures with quota 1\n{rows}");
    }
    // A second pass grows the collection: pass 0 is the one-pass collection's bytes, pass 1
    // adds recordings named _p1 (for any --jobs), and resuming with more passes keeps both.
    let (p2, p2j) = (scratch("collect-p2"), scratch("collect-p2j"));
    assert!(
        collect(&p2, &["--passes", "2", "--jobs", "2"])
            .status
            .success()
    );
    assert!(
        collect(&p2j, &["--passes", "2", "--jobs", "1"])
            .status
            .success()
    );
    let two = files(&p2);
    assert!(
        two == files(&p2j),
        "passes: the same bytes for --jobs 1 and 2"
    );
    let pass0: Vec<_> = two
        .iter()
        .filter(|(n, _)| !n.contains("_p1"))
        .cloned()
        .collect();
    assert!(pass0 == fa, "pass 0 is the one-pass collection");
    assert!(
        two.iter().any(|(n, _)| n.contains("_p1.safetensors")),
        "pass 1 recorded something: {:?}",
        two.iter().map(|(n, _)| n).collect::<Vec<_>>()
    );
    assert!(collect(&a, &["--resume", "--passes", "2"]).status.success());
    assert!(
        files(&a) == two,
        "a one-pass collection resumed with --passes 2"
    );
    let bad = roadtest(&[
        "collect",
        "--towns",
        "town-q",
        "--out",
        scratch("collect-bad").to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("town-q"));
}

#[test]
fn recovery_captures_are_deterministic_and_join_a_collection() {
    let recover = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "collect",
            "--recovery",
            "--towns",
            "town-a",
            "--max-spawns",
            "3",
            "--offsets-per-base",
            "2",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        roadtest(&args)
    };
    let (a, b, mixed) = (
        scratch("recovery-a"),
        scratch("recovery-b"),
        scratch("recovery-mixed"),
    );
    let out = recover(&a, &["--jobs", "2"]);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("median_s") && stdout.contains("6 recovery recordings"),
        "{stdout}"
    );
    assert!(recover(&b, &["--jobs", "1"]).status.success());
    let fa = files(&a);
    assert_eq!(fa.len(), 12, "6 captures, each a tensor file and a row");
    assert!(fa == files(&b), "the same bytes for --jobs 1 and 2");
    // Base point j takes the grid's offsets 2j and 2j + 1 (dy -3: dpsi -30, -15, ...).
    let names: Vec<&str> = fa.iter().map(|(n, _)| n.as_str()).collect();
    for offset in [
        "_rec_dy-3_dpsi-30.",
        "_rec_dy-3_dpsi-15.",
        "_rec_dy-3_dpsi+0.",
        "_rec_dy-3_dpsi+30.",
    ] {
        assert!(
            names.iter().any(|n| n.contains(offset)),
            "{offset}: {names:?}"
        );
    }
    let manifest = std::fs::read_to_string(a.join("manifest.csv")).unwrap();
    for row in manifest.lines().skip(1) {
        // The offset is the start perturbation in the internal convention: lateral -dy.
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(
            (cols[4], cols[5], cols[9]),
            ("straight", "straight", "120"),
            "{row}"
        );
        let dy: f64 = cols[0]
            .split("_dy")
            .nth(1)
            .unwrap()
            .split("_dpsi")
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let dpsi: f64 = cols[0].split("_dpsi").nth(1).unwrap().parse().unwrap();
        let (lateral, dpsi0): (f64, f64) = (cols[7].parse().unwrap(), cols[6].parse().unwrap());
        assert!(
            dy < 0.0 && lateral == -dy && dpsi0 == -dpsi,
            "dy right-positive, lateral left-positive: {row}"
        );
    }
    // Added to a route-generator collection, either order: the manifest lists both kinds.
    assert!(collect(&mixed, &[]).status.success());
    let demos = std::fs::read_to_string(mixed.join("manifest.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(
        recover(&mixed, &[]).status.code() == Some(2),
        "an existing collection needs --resume"
    );
    assert!(recover(&mixed, &["--resume"]).status.success());
    let both = std::fs::read_to_string(mixed.join("manifest.csv")).unwrap();
    assert_eq!(both.lines().count() - 1, demos + 6, "{both}");
    assert!(collect(&mixed, &["--resume"]).status.success());
    assert_eq!(
        std::fs::read_to_string(mixed.join("manifest.csv")).unwrap(),
        both
    );
    // Resuming keeps the recordings; a protocol that is not a recovery grid is exit 2.
    assert!(recover(&a, &["--resume"]).status.success());
    assert!(files(&a) == fa);
    let bad = recover(&scratch("recovery-bad"), &["--protocol", "in-distribution"]);
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("expected a recovery protocol"), "{err}");
}

#[test]
fn captures_among_traffic_are_deterministic_and_see_the_cars() {
    let (a, b, alone) = (
        scratch("traffic-a"),
        scratch("traffic-b"),
        scratch("traffic-alone"),
    );
    assert!(
        collect(&a, &["--traffic", "15", "--jobs", "2"])
            .status
            .success()
    );
    assert!(
        collect(&b, &["--traffic", "15", "--jobs", "1"])
            .status
            .success()
    );
    assert!(collect(&alone, &[]).status.success());
    let (fa, fl) = (files(&a), files(&alone));
    assert!(!fa.is_empty());
    assert!(fa == files(&b), "the same bytes for --jobs 1 and 2");
    assert!(fa != fl, "the cars change what the sensors record");
    let bad = collect(&scratch("traffic-bad"), &["--traffic", "100"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--traffic"));
}
