//! The report's CSV tables (for pandas): one writer per table, rows in the results' order.

use super::{Csv, Files, Sink, num};
use crate::eval::run::record::f6;
use crate::study::StudyError;
use crate::study::across_models::fit_target;
use crate::study::plan::minutes_label;
use crate::study::results::StudyResults;

fn table(header: &[&str]) -> Result<csv::Writer<Vec<u8>>, StudyError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)?;
    Ok(w)
}

fn bytes(w: csv::Writer<Vec<u8>>) -> Result<Vec<u8>, StudyError> {
    w.into_inner()
        .map_err(|e| StudyError::Csv(e.error().to_string()))
}

impl Sink for Csv {
    fn files(&self, r: &StudyResults) -> Result<Files, StudyError> {
        let mut files = vec![
            ("cells.csv".to_string(), cells(r)?),
            ("settings.csv".to_string(), settings(r)?),
        ];
        if r.fits.is_some() {
            files.push(("power_law.csv".into(), power_law(r)?));
        }
        if !r.effects.is_empty() {
            files.push(("perturb_effects.csv".into(), effects(r)?));
        }
        if !r.contrasts.is_empty() {
            files.push(("differences.csv".into(), differences(r)?));
        }
        Ok(files)
    }
}

fn cells(r: &StudyResults) -> Result<Vec<u8>, StudyError> {
    let mut w = table(&[
        "study",
        "cell",
        "setting",
        "collection",
        "inputs",
        "minutes",
        "training_seed",
        "evaluation",
        "metric",
        "value",
        "lo",
        "hi",
        "episodes",
    ])?;
    for row in &r.cell_rows {
        let (c, e) = (row.cell, &row.estimate);
        w.write_record([
            r.name().to_string(),
            c.name.clone(),
            c.setting(),
            c.collection.clone(),
            c.inputs.clone().unwrap_or_default(),
            minutes_label(c.minutes),
            c.training_seed.to_string(),
            row.evaluation.clone(),
            row.metric.to_string(),
            num(e.value),
            num(e.lo),
            num(e.hi),
            row.episodes.to_string(),
        ])?;
    }
    bytes(w)
}

fn settings(r: &StudyResults) -> Result<Vec<u8>, StudyError> {
    let mut w = table(&[
        "study",
        "setting",
        "collection",
        "inputs",
        "minutes",
        "evaluation",
        "metric",
        "value",
        "lo",
        "hi",
        "training_seeds",
        "episodes",
    ])?;
    for row in &r.setting_rows {
        let (c, e) = (row.cell, &row.estimate);
        w.write_record([
            r.name().to_string(),
            c.setting(),
            c.collection.clone(),
            c.inputs.clone().unwrap_or_default(),
            minutes_label(c.minutes),
            row.evaluation.clone(),
            row.metric.to_string(),
            num(e.value),
            num(e.lo),
            num(e.hi),
            e.seeds.to_string(),
            row.episodes.to_string(),
        ])?;
    }
    bytes(w)
}

fn power_law(r: &StudyResults) -> Result<Vec<u8>, StudyError> {
    let mut w = table(&[
        "study",
        "series",
        "evaluation",
        "metric",
        "fitted_to",
        "slope",
        "slope_lo",
        "slope_hi",
        "per_doubling",
        "points",
        "training_seeds",
        "points_at_floor",
    ])?;
    for f in r.fits.iter().flatten() {
        let m = crate::eval::statistics::summary::any_metric(f.metric).expect("declared");
        let fitted_to = if fit_target(m, 0.25) != 0.25 {
            format!("1 - {}", f.metric)
        } else {
            f.metric.to_string()
        };
        w.write_record([
            r.name().to_string(),
            f.series.clone(),
            f.evaluation.clone(),
            f.metric.to_string(),
            fitted_to,
            num(f.law.slope),
            num(f.law.lo),
            num(f.law.hi),
            num(f.law.per_doubling),
            f.points.to_string(),
            f.seeds.to_string(),
            f.law.at_floor.to_string(),
        ])?;
    }
    bytes(w)
}

fn effects(r: &StudyResults) -> Result<Vec<u8>, StudyError> {
    let mut w = table(&[
        "study",
        "setting",
        "evaluation",
        "perturb",
        "metric",
        "effect",
        "lo",
        "hi",
        "training_seeds",
        "clusters_changed",
        "clusters",
    ])?;
    for e in &r.effects {
        let p = &e.effect;
        w.write_record([
            r.name().to_string(),
            e.setting.clone(),
            e.protocol.clone(),
            e.perturb.clone(),
            e.metric.to_string(),
            f6(p.value),
            f6(p.lo),
            f6(p.hi),
            p.seeds.to_string(),
            p.differing_clusters.to_string(),
            p.clusters.to_string(),
        ])?;
    }
    bytes(w)
}

fn differences(r: &StudyResults) -> Result<Vec<u8>, StudyError> {
    let mut w = table(&[
        "study",
        "setting",
        "reference",
        "evaluation",
        "metric",
        "difference",
        "lo",
        "hi",
        "training_seeds",
        "reference_training_seeds",
    ])?;
    for c in &r.contrasts {
        w.write_record([
            r.name().to_string(),
            c.setting.clone(),
            c.reference.clone(),
            c.evaluation.clone(),
            c.metric.to_string(),
            num(c.difference.value),
            num(c.difference.lo),
            num(c.difference.hi),
            c.seeds.0.to_string(),
            c.seeds.1.to_string(),
        ])?;
    }
    bytes(w)
}
