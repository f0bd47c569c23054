//! A study file (`scenarios/studies/NAME.toml`) and its expansion into cells.
//!
//! A cell is one model to train: one value of every training axis (collection, input
//! set, data minutes) and one training seed. Evaluation-time perturbations are not cells:
//! every cell's model is evaluated under each of them, since they need no training.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The study file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// What the study is and how it is run.
    pub study: StudySection,
    /// Overrides of the base training config's `[train]` table (steps, batch, ...).
    #[serde(default)]
    pub train: toml::Table,
    /// The collections cells train on, by name: `roadtest collect`'s options.
    pub collections: BTreeMap<String, CollectionSpec>,
    /// Input sets, by name: overrides of the base config's `[model]` input keys.
    #[serde(default)]
    pub inputs: BTreeMap<String, InputSet>,
    /// Evaluation-time perturbations, by name: keys of a protocol's `[perturb]` table.
    #[serde(default)]
    pub perturbs: BTreeMap<String, toml::Table>,
    /// The axes.
    #[serde(default)]
    pub axes: Axes,
}

/// The `[study]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySection {
    /// Names the study (its default output folder is runs/studies/NAME).
    pub name: String,
    /// One line on what it asks.
    #[serde(default)]
    pub description: String,
    /// The training config every cell starts from (a file, or a built-in such as
    /// training/configs/compact.toml).
    pub base: String,
    /// Protocols every cell's model is evaluated on (names or files).
    pub protocols: Vec<String>,
    /// Training seeds: every setting is trained once per seed (the outer cluster of the
    /// report's intervals).
    pub training_seeds: Vec<u64>,
}

/// A collection: where it lives and how `roadtest collect` makes it.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollectionSpec {
    /// An existing collection to use as it is, or where to make it (default: the study's
    /// collections/NAME folder).
    pub dataset: Option<PathBuf>,
    /// Comma-separated towns (default: the training towns).
    pub towns: Option<Vec<String>>,
    /// Captures per spawn point (`--passes`).
    pub passes: Option<usize>,
    /// Frames per capture.
    pub frames: Option<usize>,
    /// The collection's seed.
    pub seed: Option<u64>,
    /// Only the first N spawn points of each town.
    pub max_spawns: Option<usize>,
    /// Attempts per spawn point.
    pub retries: Option<usize>,
    /// The paper's start jitter (default true).
    pub start_jitter: Option<bool>,
    /// Recovery-route captures added: offsets per base point (0 or absent: none).
    pub recovery_offsets_per_base: Option<usize>,
}

/// An input set: which inputs the model reads.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSet {
    /// The camera (`model.rgb`).
    pub rgb: Option<bool>,
    /// The LiDAR bird's-eye view (`model.lidar`).
    pub lidar: Option<bool>,
    /// The first-successor lane waypoints (`model.waypoints`).
    pub waypoints: Option<bool>,
    /// Speed and controls (`model.telemetry`).
    pub telemetry: Option<bool>,
    /// The route's waypoints (`model.route`).
    pub route: Option<bool>,
    /// The high-level command (`model.command`).
    pub command: Option<bool>,
}

/// The `[axes]` table; an absent axis has the one value the base config gives.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// Minutes of driving each cell trains on (`data.minutes`).
    pub minutes: Option<Vec<f64>>,
    /// Names of `[collections.*]`.
    pub collection: Option<Vec<String>>,
    /// Names of `[inputs.*]`.
    pub inputs: Option<Vec<String>>,
    /// Names of `[perturbs.*]` (and `none`: the protocol as it is), evaluation-time.
    pub perturb: Option<Vec<String>>,
}

/// The perturbation name meaning "the protocol as it is".
pub const NO_PERTURB: &str = "none";

/// The marker file of a finished cell (its folder is `cells/NAME/` of the study folder).
pub const CELL_DONE: &str = "cell.toml";

/// Folder names of a cell's evaluations: the protocol's file stem, `@PERTURB` when
/// perturbed.
pub fn eval_label(protocol: &str, perturb: &str) -> String {
    let stem = Path::new(protocol)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| protocol.to_string());
    if perturb == NO_PERTURB {
        stem
    } else {
        format!("{stem}@{perturb}")
    }
}

/// Every evaluation label of a cell: each protocol under each perturbation.
pub fn eval_labels(study: &Study) -> Vec<String> {
    (study.file.study.protocols.iter())
        .flat_map(|p| study.perturbs.iter().map(move |x| eval_label(p, x)))
        .collect()
}

/// One model to train.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Position in the study's cell list (what `--cell i/N` slices).
    pub index: usize,
    /// Its folder's name under cells/.
    pub name: String,
    /// The collection's name.
    pub collection: String,
    /// The input set's name (None: the base config's inputs).
    pub inputs: Option<String>,
    /// Data minutes (None: all of the collection).
    pub minutes: Option<f64>,
    /// The training seed.
    pub training_seed: u64,
}

impl Cell {
    /// The axis values without the training seed: what the report groups by.
    pub fn setting(&self) -> String {
        let mut parts = vec![self.collection.clone()];
        parts.extend(self.inputs.clone());
        parts.push(minutes_label(self.minutes));
        parts.join("-")
    }
}

/// `30min`, `7.5min` or `all`.
pub fn minutes_label(minutes: Option<f64>) -> String {
    match minutes {
        Some(m) => format!(
            "{}min",
            crate::eval::run::record::f6(m)
                .trim_end_matches('0')
                .trim_end_matches('.')
        ),
        None => "all".into(),
    }
}

/// A parsed, checked study.
#[derive(Debug, Clone)]
pub struct Study {
    /// The file it came from.
    pub path: PathBuf,
    /// Its text.
    pub file: StudyFile,
    /// Its cells, in order.
    pub cells: Vec<Cell>,
    /// Its evaluation-time perturbations, in order (`none` for the protocol as it is).
    pub perturbs: Vec<String>,
}

/// A name usable as a folder name.
fn check_name(source: &str, key: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.')
        && !name.starts_with('.');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{source}: {key}: {name:?} is not a name (letters, digits, '-', '_', '.')"
        ))
    }
}

/// The values of an axis that names tables, checked against them.
fn named<T>(
    source: &str,
    key: &str,
    given: &Option<Vec<String>>,
    tables: &BTreeMap<String, T>,
    table: &str,
) -> Result<Option<Vec<String>>, String> {
    let Some(values) = given else {
        return Ok(None);
    };
    if values.is_empty() {
        return Err(format!("{source}: {key}: lists no value"));
    }
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            return Err(format!("{source}: {key}: lists {v:?} twice"));
        }
        let as_is = key == "axes.perturb" && v == NO_PERTURB;
        if !as_is && !tables.contains_key(v) {
            return Err(format!(
                "{source}: {key}: {v:?} names no [{table}.{v}] table (known: {})",
                tables.keys().cloned().collect::<Vec<_>>().join(", ")
            ));
        }
    }
    Ok(Some(values.clone()))
}

impl Study {
    /// Parse and check a study; `source` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, String> {
        let source = path.display().to_string();
        let file: StudyFile =
            toml::from_str(text).map_err(|e| format!("{source}: {}", e.to_string().trim_end()))?;
        check_tables(&source, &file)?;
        let axes = &file.axes;
        let collections = match named(
            &source,
            "axes.collection",
            &axes.collection,
            &file.collections,
            "collections",
        )? {
            Some(v) => v,
            None if file.collections.len() == 1 => file.collections.keys().cloned().collect(),
            None => {
                return Err(format!(
                    "{source}: axes.collection: needed when there are several [collections.*]"
                ));
            }
        };
        let inputs = named(&source, "axes.inputs", &axes.inputs, &file.inputs, "inputs")?;
        let perturbs = named(
            &source,
            "axes.perturb",
            &axes.perturb,
            &file.perturbs,
            "perturbs",
        )?
        .unwrap_or_else(|| vec![NO_PERTURB.to_string()]);
        let minutes = minutes_axis(&source, axes.minutes.as_deref())?;
        let input_values: Vec<Option<String>> = match &inputs {
            None => vec![None],
            Some(v) => v.iter().cloned().map(Some).collect(),
        };
        let cells = expand(
            &collections,
            &input_values,
            &minutes,
            &file.study.training_seeds,
        );
        // A cell's folder is its name: two settings that read the same (collection `a-b`
        // with inputs `c`, collection `a` with inputs `b-c`; minutes equal to six
        // decimals) would share one folder, and the second would take the first's model.
        for (i, cell) in cells.iter().enumerate() {
            if let Some(other) = cells[..i].iter().find(|c| c.name == cell.name) {
                return Err(format!(
                    "{source}: cells {} and {} are both named {:?} (collection {:?}, inputs {:?}, minutes {:?} against collection {:?}, inputs {:?}, minutes {:?}): rename a collection or an input set so that every cell's name is its own",
                    other.index,
                    cell.index,
                    cell.name,
                    other.collection,
                    other.inputs,
                    other.minutes,
                    cell.collection,
                    cell.inputs,
                    cell.minutes
                ));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
            cells,
            perturbs,
        })
    }

    /// Read and check a study file.
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let text = crate::fsutil::read_to_string(path)
            .map_err(|e| format!("{}: cannot read the study: {e}", path.display()))?;
        Self::parse(&text, path)
    }

    /// The cells of slice `i` of `n` (every n-th, from i: neighbours differ in seed,
    /// so slices are of similar cost).
    pub fn slice(&self, shard: Option<(usize, usize)>) -> Vec<&Cell> {
        let (i, n) = shard.unwrap_or((0, 1));
        self.cells.iter().filter(|c| c.index % n == i).collect()
    }

    /// Whether the study varies data size (the report fits a power law).
    pub fn has_minutes_axis(&self) -> bool {
        self.file
            .axes
            .minutes
            .as_ref()
            .is_some_and(|m| m.len() >= 2)
    }
}

/// The `[study]` table, the table names and the keys a study may not set.
fn check_tables(source: &str, file: &StudyFile) -> Result<(), String> {
    let s = &file.study;
    check_name(source, "study.name", &s.name)?;
    if s.protocols.is_empty() {
        return Err(format!("{source}: study.protocols: names no protocol"));
    }
    if s.training_seeds.is_empty() {
        return Err(format!("{source}: study.training_seeds: lists no seed"));
    }
    let mut seeds = s.training_seeds.clone();
    seeds.sort();
    seeds.dedup();
    if seeds.len() != s.training_seeds.len() {
        return Err(format!(
            "{source}: study.training_seeds: lists a seed twice"
        ));
    }
    if file.collections.is_empty() {
        return Err(format!(
            "{source}: collections: needs at least one [collections.NAME] table"
        ));
    }
    for name in file
        .collections
        .keys()
        .chain(file.inputs.keys())
        .chain(file.perturbs.keys())
    {
        check_name(source, "table name", name)?;
    }
    for (name, c) in &file.collections {
        for (key, v) in [
            ("passes", c.passes),
            ("frames", c.frames),
            ("retries", c.retries),
        ] {
            if v == Some(0) {
                return Err(format!(
                    "{source}: collections.{name}.{key}: must be at least 1"
                ));
            }
        }
    }
    if file.perturbs.contains_key(NO_PERTURB) {
        return Err(format!(
            "{source}: perturbs.{NO_PERTURB}: the name is reserved for the protocol as it is"
        ));
    }
    for key in file.train.keys() {
        if key == "seed" {
            return Err(format!(
                "{source}: train.seed: set study.training_seeds instead"
            ));
        }
    }
    Ok(())
}

/// The minutes axis: positive, finite, each once (absent: all of the collection).
fn minutes_axis(source: &str, given: Option<&[f64]>) -> Result<Vec<Option<f64>>, String> {
    let Some(ms) = given else {
        return Ok(vec![None]);
    };
    if ms.is_empty() {
        return Err(format!("{source}: axes.minutes: lists no value"));
    }
    for (i, m) in ms.iter().enumerate() {
        if !(*m > 0.0 && m.is_finite()) {
            return Err(format!(
                "{source}: axes.minutes: {m} is not a positive number"
            ));
        }
        if ms[..i].contains(m) {
            return Err(format!("{source}: axes.minutes: lists {m} twice"));
        }
    }
    Ok(ms.iter().map(|m| Some(*m)).collect())
}

/// Every cell: collection x inputs x minutes x training seed, in that nesting.
fn expand(
    collections: &[String],
    inputs: &[Option<String>],
    minutes: &[Option<f64>],
    seeds: &[u64],
) -> Vec<Cell> {
    let mut cells = Vec::new();
    for c in collections {
        for i in inputs {
            for m in minutes {
                for &seed in seeds {
                    let mut cell = Cell {
                        index: cells.len(),
                        name: String::new(),
                        collection: c.clone(),
                        inputs: i.clone(),
                        minutes: *m,
                        training_seed: seed,
                    };
                    cell.name = format!("{}-seed{seed}", cell.setting());
                    cells.push(cell);
                }
            }
        }
    }
    cells
}

/// Where a cell stands, from its folder: done, or how far its training and its
/// evaluations got (a long study is watched with `study plan`).
pub fn progress(study: &Study, dir: &Path) -> String {
    if dir.join(CELL_DONE).exists() {
        return "done".into();
    }
    if !dir.exists() {
        return "not started".into();
    }
    let labels = eval_labels(study);
    let evaluated = labels
        .iter()
        .filter(|l| dir.join("eval").join(l).join("summary.csv").exists())
        .count();
    if dir.join("policy").join("policy.toml").exists() {
        return format!("trained; {evaluated} of {} evaluations", labels.len());
    }
    let steps = crate::fsutil::read_to_string(dir.join("train.toml"))
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("train")?.get("steps")?.as_integer());
    // Checkpoints are `step_NNNNNN.state.toml`, the state written last.
    let checkpoint = std::fs::read_dir(dir.join("train").join("checkpoints"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("step_")?
                .strip_suffix(".state.toml")?
                .parse::<u64>()
                .ok()
        })
        .max();
    match (checkpoint, steps) {
        (Some(c), Some(n)) => format!("training: checkpoint of step {c} of {n}"),
        (Some(c), None) => format!("training: checkpoint of step {c}"),
        (None, _) => "training: no checkpoint yet".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[study]
name = "t"
base = "training/configs/compact.toml"
protocols = ["recovery"]
training_seeds = [1, 2]

[train]
steps = 10

[collections.demos]
passes = 1

[inputs.route]
waypoints = false
route = true

[perturbs.noise]
route_noise_m = 1.0

[axes]
minutes = [7, 30]
inputs = ["route"]
perturb = ["none", "noise"]
"#;

    fn parse(text: &str) -> Result<Study, String> {
        Study::parse(text, Path::new("s.toml"))
    }

    #[test]
    fn cells_are_the_axes_product_times_training_seeds() {
        let s = parse(GOOD).unwrap();
        let names: Vec<&str> = s.cells.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "demos-route-7min-seed1",
                "demos-route-7min-seed2",
                "demos-route-30min-seed1",
                "demos-route-30min-seed2"
            ]
        );
        assert_eq!(s.perturbs, ["none", "noise"]);
        assert!(s.has_minutes_axis());
        // Slices cover every cell exactly once.
        for n in 1..=5 {
            let mut seen: Vec<usize> = (0..n)
                .flat_map(|i| s.slice(Some((i, n))).into_iter().map(|c| c.index))
                .collect();
            seen.sort();
            assert_eq!(seen, [0, 1, 2, 3], "n {n}");
        }
    }

    #[test]
    fn settings_that_would_share_a_cell_folder_are_refused_at_plan_time() {
        let e = parse(&GOOD.replace("minutes = [7, 30]", "minutes = [7.0000001, 7.0000002]"))
            .unwrap_err();
        assert!(
            e.starts_with("s.toml") && e.contains("both named \"demos-route-7min-seed1\""),
            "{e}"
        );
        // Collection `demos` with inputs `route-x`, collection `demos-route` with `x`.
        let hyphens = GOOD
            .replace(
                "[collections.demos]",
                "[collections.demos-route]\npasses = 1\n\n[collections.demos]",
            )
            .replace(
                "[inputs.route]",
                "[inputs.x]\nroute = true\n\n[inputs.route-x]",
            )
            .replace(
                "inputs = [\"route\"]",
                "inputs = [\"route-x\", \"x\"]\ncollection = [\"demos\", \"demos-route\"]",
            );
        let e = parse(&hyphens).unwrap_err();
        assert!(e.contains("both named \"demos-route-x-7min-seed1\""), "{e}");
    }

    #[test]
    fn bad_studies_name_the_file_and_the_key() {
        let e = parse(&GOOD.replace("[axes]", "[axes]\ncolour = [1]")).unwrap_err();
        assert!(
            e.starts_with("s.toml") && e.contains("unknown field `colour`"),
            "{e}"
        );
        let e =
            parse(&GOOD.replace("inputs = [\"route\"]", "inputs = [\"rgb-only\"]")).unwrap_err();
        assert!(
            e.contains("axes.inputs") && e.contains("[inputs.rgb-only]"),
            "{e}"
        );
        let e = parse(&GOOD.replace("minutes = [7, 30]", "minutes = [7, -1]")).unwrap_err();
        assert!(e.contains("axes.minutes"), "{e}");
        let e =
            parse(&GOOD.replace("training_seeds = [1, 2]", "training_seeds = [1, 1]")).unwrap_err();
        assert!(e.contains("study.training_seeds"), "{e}");
        let e = parse(&GOOD.replace("steps = 10", "seed = 4")).unwrap_err();
        assert!(e.contains("train.seed"), "{e}");
        let e = parse(&GOOD.replace("passes = 1", "passes = 0")).unwrap_err();
        assert!(e.contains("collections.demos.passes"), "{e}");
        let e = parse(&GOOD.replace("[perturbs.noise]", "[perturbs.none]")).unwrap_err();
        assert!(e.contains("reserved"), "{e}");
    }
}
