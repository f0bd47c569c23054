//! `roadtest verify`: a run made again from its run.toml is byte-identical (exit 0); a
//! doctored episode is named with its column (exit 1); a run on exact kernels records
//! them and verifies; shards on other kernels do not merge.

mod common;

use std::path::Path;

use common::{data, example, roadtest, scratch, stderr, stdout};

fn tiny() -> String {
    example("tiny.onnx")
}

fn evaluate(policy: &str, out: &Path, extra: &[&str]) {
    let protocol = data("mini-routes.toml");
    let mut args = vec![
        "evaluate",
        "--protocol",
        &protocol,
        "--policy",
        policy,
        "--engine",
        "tract",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = roadtest(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_run_verifies_and_a_doctored_episode_is_named() {
    let dir = scratch("verify-run");
    let run = dir.join("tiny");
    evaluate(&tiny(), &run, &["--kernels", "exact", "--shard", "0/2"]);
    let toml = std::fs::read_to_string(run.join("run.toml")).unwrap();
    assert!(toml.contains("kernels = \"exact\""), "{toml}");
    let o = roadtest(&["verify", run.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("4 of 4 episodes re-run"),
        "{}",
        stdout(&o)
    );
    assert!(
        stdout(&o).contains("every one byte-identical"),
        "{}",
        stdout(&o)
    );
    let o = roadtest(&["verify", run.to_str().unwrap(), "--sample", "2"]);
    assert!(
        stdout(&o).contains("2 of 4 episodes re-run"),
        "{}",
        stdout(&o)
    );
    // One raw measurement doctored: the episode and the column are named.
    let csv = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    let col = header.iter().position(|c| c == "distance_km").unwrap();
    let mut rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    let doctored: f64 = rows[1][col].parse::<f64>().unwrap() + 0.001;
    let mut fields: Vec<String> = rows[1].iter().map(String::from).collect();
    fields[col] = format!("{doctored:.6}");
    rows[1] = csv::StringRecord::from(fields);
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header).unwrap();
    for r in &rows {
        w.write_record(r).unwrap();
    }
    std::fs::write(run.join("episodes.csv"), w.into_inner().unwrap()).unwrap();
    let o = roadtest(&["verify", run.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let said = stdout(&o);
    let episode = &rows[1][0];
    assert!(
        said.contains("1 of 4 episodes re-run differ")
            && said.contains(&format!("episode {episode} "))
            && said.contains("column `distance_km`"),
        "{said}"
    );
}

#[test]
fn shards_on_other_kernels_do_not_merge() {
    let dir = scratch("verify-kernels");
    evaluate(
        &tiny(),
        &dir.join("s0"),
        &["--kernels", "exact", "--shard", "0/2"],
    );
    evaluate(&tiny(), &dir.join("s1"), &["--shard", "1/2"]);
    let o = roadtest(&[
        "merge",
        "--out",
        dir.join("m").to_str().unwrap(),
        dir.join("s0").to_str().unwrap(),
        dir.join("s1").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("kernels (exact vs native"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_leaderboard_row_verifies_and_a_doctored_one_is_named() {
    let dir = scratch("verify-row");
    let run = dir.join("tiny");
    let board = dir.join("board.csv");
    evaluate(
        &tiny(),
        &run,
        &[
            "--kernels",
            "exact",
            "--shard",
            "1/2",
            "--leaderboard",
            board.to_str().unwrap(),
        ],
    );
    let o = roadtest(&["verify", board.to_str().unwrap(), "--row", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    assert!(
        stdout(&o).contains("row 1 (mini-routes, ")
            && stdout(&o).contains("every one byte-identical"),
        "{}",
        stdout(&o)
    );
    // One number of the row doctored: the row fails, naming the column.
    let text = std::fs::read_to_string(&board).unwrap();
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().unwrap().clone();
    let mut row = reader.records().next().unwrap().unwrap();
    let at = header.iter().position(|h| h == "km").unwrap();
    let km = row[at].to_string();
    let doctored = format!("{:.6}", km.parse::<f64>().unwrap() + 0.5);
    let fields: Vec<String> = (row.iter().enumerate())
        .map(|(i, f)| if i == at { doctored.clone() } else { f.into() })
        .collect();
    row = csv::StringRecord::from(fields);
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header).unwrap();
    w.write_record(&row).unwrap();
    std::fs::write(&board, w.into_inner().unwrap()).unwrap();
    let o = roadtest(&["verify", board.to_str().unwrap(), "--row", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stdout(&o).contains(&format!(
            "column `km` is {doctored} in the leaderboard and {km} from"
        )),
        "{}",
        stdout(&o)
    );
    let o = roadtest(&["verify", board.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--row N"), "{}", stderr(&o));
}
