//! Bounded mutation fuzzing of the parsers that read user files: protocol TOML,
//! OpenDRIVE, the policy manifest, the vehicle spec, a run's `run.toml` and
//! `episodes.csv`, and `.npy` reference arrays. Each case takes a valid file, applies a few seeded
//! random edits (byte flips, deletions, duplications, inserted tokens) and parses it: the
//! parser must return — a value or an error that names the file — and never panic. The
//! seeds are fixed, so a failure reproduces; the case counts keep the suite fast.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "\"",
    "\n",
    "-1",
    "1e30",
    "nan",
    "inf",
    "0",
    "<",
    ">",
    "/>",
    "</road>",
    "x=\"",
    "length=\"-",
    "[[",
    "{",
    "}",
    ",",
    "\u{0}",
    "\u{fffd}",
    "true",
    "9999999999999999999",
];

/// `text` with one to four random edits.
fn mutate(rng: &mut ChaCha8Rng, text: &str) -> String {
    String::from_utf8_lossy(&mutate_bytes(rng, text.as_bytes())).into_owned()
}

/// `bytes` with one to four random edits.
fn mutate_bytes(rng: &mut ChaCha8Rng, bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        if b.is_empty() {
            b.extend_from_slice(b"x");
        }
        let at = rng.random_range(0..b.len());
        match rng.random_range(0..5) {
            0 => b[at] = rng.random(),
            1 => {
                let end = (at + rng.random_range(1..64)).min(b.len());
                b.drain(at..end);
            }
            2 => {
                let end = (at + rng.random_range(1..64)).min(b.len());
                let piece = b[at..end].to_vec();
                b.splice(at..at, piece);
            }
            3 => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                b.splice(at..at, t.bytes());
            }
            _ => b.truncate(at),
        }
    }
    b
}

/// Run `parse` on `cases` mutants of `seed`; returns how many parsed and how many erred.
fn fuzz(
    name: &str,
    seed: &str,
    cases: usize,
    parse: &dyn Fn(&str) -> Result<(), String>,
) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed ^ name.len() as u64);
    let (mut ok, mut err) = (0, 0);
    for case in 0..cases {
        let text = mutate(&mut rng, seed);
        match catch_unwind(AssertUnwindSafe(|| parse(&text))) {
            Ok(Ok(())) => ok += 1,
            Ok(Err(_)) => err += 1,
            Err(_) => panic!("{name}: case {case} panicked on:\n{text}"),
        }
    }
    eprintln!("{name}: {cases} mutants, {ok} parsed, {err} refused, no panic");
    (ok, err)
}

#[test]
fn protocol_files_never_panic() {
    let seed = std::fs::read_to_string(root().join("scenarios/protocols/recovery.toml")).unwrap();
    let (_, err) = fuzz("protocol", &seed, 3000, &|text| {
        bench_core::eval::Protocol::from_toml("fuzz.toml", text)
            .map(|_| ())
            .map_err(|e| {
                let e = e.to_string();
                assert!(e.starts_with("fuzz.toml"), "the file is named: {e}");
                e
            })
    });
    assert!(err > 0, "most mutants are refused");
}

#[test]
fn opendrive_files_never_panic() {
    let seed = std::fs::read_to_string(root().join("scenarios/towns/town-a.xodr")).unwrap();
    fuzz("opendrive", &seed, 400, &|text| {
        bench_core::world::map::RoadMap::from_xml("fuzz", "fuzz.xodr", text)
            .map(|_| ())
            .map_err(|e| {
                let e = e.to_string();
                assert!(e.starts_with("fuzz.xodr"), "the file is named: {e}");
                e
            })
    });
}

#[test]
fn policy_manifests_never_panic() {
    let dir = std::env::temp_dir().join(format!("roadtest-fuzz-manifest-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(
        root().join("policies/examples/tiny.onnx"),
        dir.join("m.onnx"),
    )
    .unwrap();
    let seed = "[policy]\nname = \"mine\"\nmodel = \"m.onnx\"\ncontract = \"roadtest.obs.v1\"\nhistory_k = 5\n[inputs]\nwaypoints = \"waypoints\"\n[outputs]\naction = \"action\"\n";
    let path = dir.join("policy.toml");
    fuzz("manifest", seed, 1500, &|text| {
        std::fs::write(&path, text).unwrap();
        policies::onnx::Manifest::from_file(&path)
            .map(|_| ())
            .map_err(|e| {
                let e = e.to_string();
                assert!(e.contains("policy.toml"), "the file is named: {e}");
                e
            })
    });
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vehicle_specs_never_panic() {
    let seed = std::fs::read_to_string(root().join("scenarios/vehicles/sedan.toml")).unwrap();
    let (_, err) = fuzz("vehicle", &seed, 2000, &|text| {
        match bench_core::world::sim::VehicleSpec::from_toml("fuzz.toml", text) {
            Ok(spec) => {
                // What parses is what the physics can take: every number finite.
                let shown = format!("{spec:?}");
                assert!(!shown.contains("NaN") && !shown.contains("inf"), "{shown}");
                Ok(())
            }
            Err(e) => {
                let e = e.to_string();
                assert!(e.starts_with("fuzz.toml"), "the file is named: {e}");
                Err(e)
            }
        }
    });
    assert!(err > 0, "most mutants are refused");
}

#[test]
fn run_files_never_panic() {
    let dir = std::env::temp_dir().join(format!("roadtest-fuzz-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = root().join("results/recovery-bundled");
    let seed = std::fs::read_to_string(run.join("run.toml")).unwrap();
    fuzz("run.toml", &seed, 1500, &|text| {
        std::fs::write(dir.join("run.toml"), text).unwrap();
        bench_core::eval::run::rundir::read_run_toml(&dir)
            .map(|_| ())
            .map_err(|e| {
                let e = e.to_string();
                assert!(e.contains("run.toml"), "the file is named: {e}");
                e
            })
    });
    let episodes = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    let seed: String = episodes
        .lines()
        .take(12)
        .map(|l| format!("{l}\n"))
        .collect();
    fuzz("episodes.csv", &seed, 1500, &|text| {
        bench_core::eval::parse_episodes_csv(text, "fuzz.csv")
            .map(|_| ())
            .map_err(|e| {
                let e = e.to_string();
                assert!(e.starts_with("fuzz.csv"), "the file is named: {e}");
                e
            })
    });
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn npy_headers_never_panic() {
    let array = policies::npy::Array {
        shape: vec![2, 3],
        data: vec![0.5; 6],
    };
    let seed = policies::npy::to_bytes(&array);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed ^ 3);
    let (mut ok, mut err) = (0, 0);
    for case in 0..3000 {
        // Most edits land in the header (the first 128 bytes), where the parser reads
        // the shape whose product sizes the allocation.
        let bytes = mutate_bytes(&mut rng, &seed);
        match catch_unwind(AssertUnwindSafe(|| policies::npy::parse(&bytes))) {
            Ok(Ok(a)) => {
                assert_eq!(a.shape.iter().product::<usize>(), a.data.len());
                ok += 1;
            }
            Ok(Err(_)) => err += 1,
            Err(_) => panic!("npy: case {case} panicked on {bytes:?}"),
        }
    }
    eprintln!("npy: 3000 mutants, {ok} parsed, {err} refused, no panic");
    assert!(err > 0);
}
