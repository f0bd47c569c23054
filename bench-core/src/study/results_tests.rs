//! Known answers for a study's results on hand-built cells: every route of a model
//! completes the same share, so each estimate and fit has one exact value.

use std::collections::BTreeMap;
use std::path::Path;

use super::*;
use crate::study::finished::Finished;
use crate::study::sinks::{Csv, Markdown, Sink};

const MINUTES: &str = r#"
[study]
name = "t"
base = "training/configs/compact.toml"
protocols = ["in-distribution"]
training_seeds = [1, 2]

[collections.demos]

[axes]
minutes = [10.0, 20.0, 40.0]
"#;

const INPUTS: &str = r#"
[study]
name = "u"
base = "training/configs/compact.toml"
protocols = ["in-distribution"]
training_seeds = [1, 2]

[collections.demos]

[inputs.a]
route = false

[inputs.b]
route = true

[axes]
inputs = ["a", "b"]
"#;

/// Eight routes on two towns, each completing `completion` of its length.
fn episodes(completion: f64) -> Vec<EpisodeRecord> {
    (0..8)
        .map(|i| EpisodeRecord {
            index: i,
            town: if i < 4 { "a" } else { "b" }.into(),
            route: i % 4,
            route_completion: completion,
            driving_score: completion,
            distance_km: 0.4 * completion,
            ..EpisodeRecord::default()
        })
        .collect()
}

fn finished<'a>(study: &'a Study, completion: impl Fn(&Cell) -> f64) -> Vec<Finished<'a>> {
    (study.cells.iter())
        .map(|cell| Finished {
            cell,
            runs: BTreeMap::from([("in-distribution".to_string(), episodes(completion(cell)))]),
        })
        .collect()
}

fn text(files: &[(String, Vec<u8>)], name: &str) -> String {
    let (_, bytes) = files.iter().find(|(n, _)| n == name).expect(name);
    String::from_utf8(bytes.clone()).unwrap()
}

#[test]
fn a_shortfall_that_halves_per_doubling_fits_a_slope_of_minus_one() {
    let study = Study::parse(MINUTES, Path::new("t.toml")).unwrap();
    // 10, 20, 40 minutes: the shortfall 0.5, 0.25, 0.125 halves per doubling.
    let done = finished(&study, |c| 1.0 - 5.0 / c.minutes.unwrap());
    let r = StudyResults::compute(&study, &done).unwrap();

    assert_eq!(r.settings.len(), 3, "three settings of two seeds each");
    assert!(r.settings.iter().all(|(_, models)| models.len() == 2));
    assert_eq!(
        r.cell_rows.len(),
        6 * METRICS.len(),
        "a row per cell and metric"
    );
    let e = r
        .estimate("demos-20min", "in-distribution", "route_completion")
        .unwrap();
    assert_eq!((e.value, e.seeds), (0.75, 2));
    // Every resample is 0.75, so the interval falls back to Wilson's over a model's 8
    // routes (6 of 8): centre (0.75 + 1.96^2/16) / (1 + 1.96^2/8), the known [0.409, 0.929].
    assert!(
        (e.lo - 0.4093).abs() < 1e-4 && (e.hi - 0.9285).abs() < 1e-4,
        "{e:?}"
    );

    let fits = r.fits.as_ref().expect("a minutes axis has fits");
    let f = (fits.iter())
        .find(|f| f.metric == "route_completion")
        .expect("route completion is a headline metric");
    assert!((f.law.slope + 1.0).abs() < 1e-12, "{}", f.law.slope);
    assert!((f.law.per_doubling - 0.5).abs() < 1e-12);
    assert_eq!((f.points, f.seeds, f.law.at_floor), (3, 2, 0));
    assert!(
        r.contrasts.is_empty(),
        "a minutes axis answers with the fit"
    );
    assert!(r.effects.is_empty() && r.offsets.is_empty());

    let csv = Csv.files(&r).unwrap();
    let names: Vec<&str> = csv.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["cells.csv", "settings.csv", "power_law.csv"]);
    assert!(
        text(&csv, "power_law.csv").contains(
            "t,demos,in-distribution,route_completion,1 - route_completion,-1.000000,-1.000000,-1.000000,0.500000,3,2,0"
        ),
        "{}",
        text(&csv, "power_law.csv")
    );
    let settings = text(&csv, "settings.csv");
    let row = (settings.lines())
        .find(|l| l.starts_with("t,demos-40min,demos,,40min,in-distribution,route_completion,"))
        .expect("a row per setting, evaluation and metric");
    assert!(
        row.contains(",0.875000,") && row.ends_with(",2,16"),
        "{row}"
    );
    let md = text(&Markdown.files(&r).unwrap(), "report.md");
    assert!(md.contains("| demos-10min | 2 | 0.500 ["), "{md}");
    assert!(
        md.contains(
            "| demos | in-distribution | route_completion | -1.00 [-1.00, -1.00] | 0.50 | 0 of 3 |"
        ),
        "{md}"
    );
}

/// Setting a's models complete 0.5 of every route; b's seed 1 0.9 and seed 2 0.7 (b's
/// mean is 0.8).
fn two_settings(c: &Cell) -> f64 {
    match (c.inputs.as_deref(), c.training_seed) {
        (Some("a"), _) => 0.5,
        (_, 1) => 0.9,
        _ => 0.7,
    }
}

#[test]
fn settings_without_a_minutes_axis_are_contrasted_with_the_first() {
    let study = Study::parse(INPUTS, Path::new("u.toml")).unwrap();
    let done = finished(&study, two_settings);
    let r = StudyResults::compute(&study, &done).unwrap();
    assert!(r.fits.is_none());
    let b = r
        .estimate("demos-b-all", "in-distribution", "route_completion")
        .unwrap();
    assert!((b.value - 0.8).abs() < 1e-12);
    assert!(b.lo >= 0.7 - 1e-12 && b.hi <= 0.9 + 1e-12, "{b:?}");
    let c = (r.contrasts.iter())
        .find(|c| c.metric == "route_completion")
        .expect("b against a");
    assert_eq!(
        (c.setting.as_str(), c.reference.as_str()),
        ("demos-b-all", "demos-a-all")
    );
    assert!((c.difference.value - 0.3).abs() < 1e-12);
    assert!(c.difference.lo <= 0.3 && 0.3 <= c.difference.hi);
    let csv = Csv.files(&r).unwrap();
    let names: Vec<&str> = csv.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["cells.csv", "settings.csv", "differences.csv"]);
    let md = text(&Markdown.files(&r).unwrap(), "report.md");
    assert!(
        md.contains("Each setting minus the reference `demos-a-all` (2 seeds)"),
        "{md}"
    );
}

/// How a new table joins the report: a computation over [`StudyResults`] and a sink that
/// formats it. Here: the spread of the models' own estimates within each setting.
fn seed_spread<'a>(r: &'a StudyResults) -> Vec<(String, &'a str, &'static str, f64)> {
    let mut out: Vec<(String, &str, &'static str, f64)> = Vec::new();
    for (cell, _) in &r.settings {
        for row in r
            .cell_rows
            .iter()
            .filter(|c| c.cell.setting() == cell.setting())
        {
            let v = row.estimate.value;
            match (out.iter_mut())
                .find(|o| o.0 == cell.setting() && o.1 == row.evaluation && o.2 == row.metric)
            {
                Some(o) => o.3 = o.3.max(v),
                None => out.push((cell.setting(), &row.evaluation, row.metric, v)),
            }
        }
    }
    for o in &mut out {
        let lo = (r.cell_rows.iter())
            .filter(|c| c.cell.setting() == o.0 && c.evaluation == o.1 && c.metric == o.2)
            .map(|c| c.estimate.value)
            .fold(f64::INFINITY, f64::min);
        o.3 -= lo;
    }
    out
}

struct SpreadCsv;

impl Sink for SpreadCsv {
    fn files(&self, r: &StudyResults) -> Result<Vec<(String, Vec<u8>)>, StudyError> {
        let mut text = String::from("setting,evaluation,metric,spread\n");
        for (s, e, m, d) in seed_spread(r) {
            text.push_str(&format!("{s},{e},{m},{d:.6}\n"));
        }
        Ok(vec![("seed_spread.csv".into(), text.into_bytes())])
    }
}

#[test]
fn a_new_table_is_a_computation_and_a_sink() {
    let study = Study::parse(INPUTS, Path::new("u.toml")).unwrap();
    let done = finished(&study, two_settings);
    let r = StudyResults::compute(&study, &done).unwrap();
    let csv = text(&SpreadCsv.files(&r).unwrap(), "seed_spread.csv");
    assert!(
        csv.contains("demos-a-all,in-distribution,route_completion,0.000000\n"),
        "{csv}"
    );
    assert!(
        csv.contains("demos-b-all,in-distribution,route_completion,0.200000\n"),
        "{csv}"
    );
}
