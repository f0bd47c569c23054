//! The demonstration dataset on disk: one safetensors file per recording (readable from
//! Python with `safetensors.numpy.load_file`, no roadtest needed) and a manifest CSV with a
//! row per recording. Tensors, frame-major:
//!
//! | name | dtype | shape |
//! |---|---|---|
//! | `rgb` | U8 | [frames, 96, 96, 3] (x / 255 gives the contract's [0, 1] values) |
//! | `lidar` | F32 | [frames, 64, 64, 1] |
//! | `telemetry` | F32 | [frames, 5] |
//! | `waypoints` | F32 | [frames, 25, 3] |
//! | `route` | F32 | [frames, 25, 3] (the waypoint encoding along the expert's route) |
//! | `command` | F32 | [frames, 4] (one-hot: follow-lane, left, straight, right) |
//! | `actions` | F32 | [frames, 3] (throttle, brake, steer; steer positive = right) |
//! | `direction` | U8 | `[frames]` (0 left, 1 straight, 2 right; the paper's 0.08 rule) |
//!
//! The file's metadata key `manifest` repeats the manifest header and row, so a
//! recording describes itself. `dataset.toml` names the format ([`FORMAT`]); a folder
//! without it predates `route` and `command` and must be collected again.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use bench_core::eval::run::record::{csv_text, ser_f6};
use bench_core::fsutil::write_atomic;
use bench_core::world::map::Maneuver;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, serialize};
use serde::{Deserialize, Serialize};

use crate::capture::Capture;
use crate::error::DataError;
use crate::windows::{Direction, windows};

/// The dataset format this roadtest writes and reads.
pub const FORMAT: &str = "roadtest.dataset.v2";
/// The file at a dataset's root that names its format.
pub const FORMAT_FILE: &str = "dataset.toml";

/// Check that the dataset folder `dir` is of [`FORMAT`] (an error that says to collect
/// again otherwise). `creating`: a folder with no manifest yet is stamped with the format.
pub fn check_format(dir: &Path, creating: bool) -> Result<(), DataError> {
    let path = dir.join(FORMAT_FILE);
    let recollect = format!(
        "re-collect it with `roadtest collect --out {}`",
        dir.display()
    );
    match bench_core::fsutil::read_to_string(&path) {
        Ok(text) => {
            let format = text
                .lines()
                .find_map(|l| l.trim().strip_prefix("format = "))
                .map(|v| v.trim().trim_matches('"').to_string());
            match format.as_deref() {
                Some(FORMAT) => Ok(()),
                Some(other) => Err(DataError::format(
                    path.display(),
                    format!(
                        "key `format`: {other:?}, expected {FORMAT:?}: a dataset of another roadtest version; {recollect}"
                    ),
                )),
                None => Err(DataError::format(
                    path.display(),
                    format!("key `format`: missing (expected format = {FORMAT:?}); {recollect}"),
                )),
            }
        }
        Err(_) if creating && !dir.join(MANIFEST_FILE).exists() => {
            let text = format!(
                "# Written by `roadtest collect`; the trainer refuses other formats.\nformat = \"{FORMAT}\"\ncontract = \"{}\"\n",
                bench_core::contract::NAME
            );
            std::fs::create_dir_all(dir).map_err(DataError::io(dir, "create"))?;
            write_atomic(&path, text.as_bytes()).map_err(DataError::io(&path, "write"))
        }
        Err(_) => Err(DataError::format(
            dir.display(),
            format!(
                "no {FORMAT_FILE}: this dataset predates format {FORMAT:?} (its recordings lack the `route` and `command` tensors of contract {}); {recollect}",
                bench_core::contract::NAME
            ),
        )),
    }
}

/// The folder of recordings inside a dataset.
pub const RECORDINGS_DIR: &str = "recordings";
/// The dataset's manifest.
pub const MANIFEST_FILE: &str = "manifest.csv";
/// The manifest's columns.
pub const MANIFEST_COLUMNS: &str = "recording,town,spawn_index,feasible,planned,verified,dpsi0_deg,lateral_m,longitudinal_m,frames,minutes,attempts,windows_left,windows_straight,windows_right";

/// One recording's manifest row.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestRow {
    /// The recording's file stem.
    pub recording: String,
    /// The town.
    pub town: String,
    /// The spawn point.
    pub spawn_index: usize,
    /// Maneuvers its next fork offers.
    pub feasible: Vec<Maneuver>,
    /// The maneuver planned.
    pub planned: Maneuver,
    /// The maneuver verified from the yaw trajectory.
    pub verified: Maneuver,
    /// Start heading perturbation, degrees.
    pub dpsi0_deg: f64,
    /// Start lateral perturbation, metres.
    pub lateral_m: f64,
    /// Start longitudinal perturbation, metres.
    pub longitudinal_m: f64,
    /// Frames recorded.
    pub frames: usize,
    /// Captures tried at this spawn point.
    pub attempts: usize,
    /// Kept windows per direction: left, straight, right.
    pub windows: [usize; 3],
}

fn names(ms: &[Maneuver]) -> String {
    ms.iter()
        .map(|m| m.to_string().to_lowercase())
        .collect::<Vec<_>>()
        .join("+")
}

/// Per-frame directions of a capture's actions.
pub fn directions(actions: &[f32]) -> Vec<Direction> {
    actions
        .chunks(3)
        .map(|a| Direction::of_steer(a[2]))
        .collect()
}

impl ManifestRow {
    /// The row of capture `c`.
    pub fn of(
        town: &str,
        pass: usize,
        c: &Capture,
        feasible: &[Maneuver],
        attempts: usize,
    ) -> Self {
        let mut counts = [0usize; 3];
        for w in windows(&directions(&c.actions)) {
            counts[w.direction as usize] += 1;
        }
        Self {
            recording: recording_name(town, c.spawn_index, pass),
            town: town.to_string(),
            spawn_index: c.spawn_index,
            feasible: feasible.to_vec(),
            planned: c.planned,
            verified: c.executed.unwrap_or(c.planned),
            dpsi0_deg: c.start.dpsi_deg,
            lateral_m: c.start.lateral_m,
            longitudinal_m: c.start.longitudinal_m,
            frames: c.frames,
            attempts,
            windows: counts,
        }
    }

    fn csv_row(&self) -> CsvRow {
        CsvRow {
            recording: self.recording.clone(),
            town: self.town.clone(),
            spawn_index: self.spawn_index,
            feasible: names(&self.feasible),
            planned: names(&[self.planned]),
            verified: names(&[self.verified]),
            dpsi0_deg: self.dpsi0_deg,
            lateral_m: self.lateral_m,
            longitudinal_m: self.longitudinal_m,
            frames: self.frames,
            minutes: self.frames as f64 * 0.05 / 60.0,
            attempts: self.attempts,
            windows_left: self.windows[0],
            windows_straight: self.windows[1],
            windows_right: self.windows[2],
        }
    }

    fn from_csv_row(r: CsvRow) -> Result<Self, String> {
        let man = |s: &str, col: &str| -> Result<Vec<Maneuver>, String> {
            s.split('+')
                .map(|m| {
                    m.parse::<Maneuver>()
                        .map_err(|_| format!("column {col}: {m:?} is not left, straight or right"))
                })
                .collect()
        };
        let one = |s: &str, col: &str| -> Result<Maneuver, String> {
            match man(s, col)?[..] {
                [m] => Ok(m),
                _ => Err(format!("column {col}: {s:?} is not one maneuver")),
            }
        };
        Ok(Self {
            feasible: man(&r.feasible, "feasible")?,
            planned: one(&r.planned, "planned")?,
            verified: one(&r.verified, "verified")?,
            recording: r.recording,
            town: r.town,
            spawn_index: r.spawn_index,
            dpsi0_deg: r.dpsi0_deg,
            lateral_m: r.lateral_m,
            longitudinal_m: r.longitudinal_m,
            frames: r.frames,
            attempts: r.attempts,
            windows: [r.windows_left, r.windows_straight, r.windows_right],
        })
    }
}

/// A manifest line as the `csv` crate reads and writes it.
#[derive(Serialize, Deserialize, Default)]
struct CsvRow {
    recording: String,
    town: String,
    spawn_index: usize,
    feasible: String,
    planned: String,
    verified: String,
    #[serde(serialize_with = "ser_f6")]
    dpsi0_deg: f64,
    #[serde(serialize_with = "ser_f6")]
    lateral_m: f64,
    #[serde(serialize_with = "ser_f6")]
    longitudinal_m: f64,
    frames: usize,
    #[serde(serialize_with = "ser_f6")]
    minutes: f64,
    attempts: usize,
    windows_left: usize,
    windows_straight: usize,
    windows_right: usize,
}

/// Manifest rows from `manifest.csv`-shaped text; `source` names it in errors, with the
/// line at fault.
pub fn parse_manifest(text: &str, source: &str) -> Result<Vec<ManifestRow>, DataError> {
    if text.lines().next() != Some(MANIFEST_COLUMNS) {
        return Err(DataError::format(
            source,
            format!(
                "the header is not the manifest's ({MANIFEST_COLUMNS}); a dataset of another roadtest version: re-collect it with `roadtest collect`"
            ),
        ));
    }
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    reader
        .deserialize::<CsvRow>()
        .map(|row| {
            let line = |e: &csv::Error| e.position().map_or(0, |p| p.line());
            let row = row.map_err(|e| {
                DataError::format(format!("{source} line {}", line(&e)), e.to_string())
            })?;
            ManifestRow::from_csv_row(row).map_err(|e| DataError::format(source, e))
        })
        .collect()
}

fn recording_path(out: &Path, recording: &str, ext: &str) -> PathBuf {
    out.join(RECORDINGS_DIR).join(format!("{recording}.{ext}"))
}

fn view<'a>(
    recording: &str,
    name: &str,
    dtype: Dtype,
    shape: Vec<usize>,
    data: &'a [u8],
) -> Result<TensorView<'a>, DataError> {
    TensorView::new(dtype, shape, data)
        .map_err(|e| DataError::format(recording, format!("tensor `{name}`: {e}")))
}

fn le_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A recording's tensors in file order: name, dtype and per-frame dims. The inputs' dims
/// are the contract's; `actions` is the contract's action, `direction` one label a frame.
/// The one statement of the layout that the writer here and the reader
/// ([`crate::batch`]) both follow.
pub fn recording_layout() -> [(&'static str, Dtype, &'static [usize]); 8] {
    use bench_core::contract::{ACTION_WIDTH, Input};
    [
        ("rgb", Dtype::U8, Input::Rgb.frame_dims()),
        ("lidar", Dtype::F32, Input::Lidar.frame_dims()),
        ("telemetry", Dtype::F32, Input::Telemetry.frame_dims()),
        ("waypoints", Dtype::F32, Input::Waypoints.frame_dims()),
        ("route", Dtype::F32, Input::Route.frame_dims()),
        ("command", Dtype::F32, Input::Command.frame_dims()),
        ("actions", Dtype::F32, &[ACTION_WIDTH]),
        ("direction", Dtype::U8, &[]),
    ]
}

/// The shape and dtype of recording tensor `name` over `frames` frames.
pub fn tensor_shape(name: &str, frames: usize) -> (Dtype, Vec<usize>) {
    let (_, dtype, dims) = recording_layout()
        .into_iter()
        .find(|(n, _, _)| *n == name)
        .expect("a tensor of the recording layout");
    let mut shape = vec![frames];
    shape.extend_from_slice(dims);
    (dtype, shape)
}

/// Write a capture's tensors as a candidate (not yet part of the dataset).
pub fn write_candidate(out: &Path, row: &ManifestRow, c: &Capture) -> Result<PathBuf, DataError> {
    let n = c.frames;
    let (lidar, tel, wp, act) = (
        le_bytes(&c.lidar),
        le_bytes(&c.telemetry),
        le_bytes(&c.waypoints),
        le_bytes(&c.actions),
    );
    let (route, command) = (le_bytes(&c.route), le_bytes(&c.command));
    let dir: Vec<u8> = directions(&c.actions).iter().map(|d| *d as u8).collect();
    let data: [&[u8]; 8] = [&c.rgb, &lidar, &tel, &wp, &route, &command, &act, &dir];
    let tensors = (recording_layout().into_iter().zip(data))
        .map(|((name, _, _), bytes)| {
            let (dtype, shape) = tensor_shape(name, n);
            Ok((name, view(&row.recording, name, dtype, shape, bytes)?))
        })
        .collect::<Result<Vec<_>, DataError>>()?;
    // One metadata key: safetensors writes a map's keys in hash order, and the file must
    // be the same bytes on every run.
    let meta: HashMap<String, String> = HashMap::from([(
        "manifest".to_string(),
        manifest_csv(std::slice::from_ref(row))
            .trim_end()
            .to_string(),
    )]);
    let bytes = serialize(tensors, Some(meta))
        .map_err(|e| DataError::format(&row.recording, e.to_string()))?;
    let path = recording_path(out, &row.recording, "candidate");
    write_atomic(&path, &bytes).map_err(DataError::io(&path, "write"))?;
    Ok(path)
}

/// Make a candidate part of the dataset: the tensors under their final name, then the row.
pub fn commit_candidate(out: &Path, candidate: &Path, row: &ManifestRow) -> Result<(), DataError> {
    let final_path = recording_path(out, &row.recording, "safetensors");
    std::fs::rename(candidate, &final_path).map_err(DataError::io(&final_path, "rename to"))?;
    let row_path = recording_path(out, &row.recording, "csv");
    write_atomic(
        &row_path,
        manifest_csv(std::slice::from_ref(row)).as_bytes(),
    )
    .map_err(DataError::io(&row_path, "write"))
}

/// Remove a recording's files (a damaged one, before it is collected again).
pub fn remove_recording(out: &Path, recording: &str) {
    for ext in ["csv", "safetensors"] {
        let _ = std::fs::remove_file(recording_path(out, recording, ext));
    }
}

/// The row of a finished recording, if it exists.
/// The recording of `town`'s spawn point `spawn_index` in collection pass `pass`:
/// `town-a_0012`, then `town-a_0012_p1`, ...
pub fn recording_name(town: &str, spawn_index: usize, pass: usize) -> String {
    match pass {
        0 => format!("{town}_{spawn_index:04}"),
        p => format!("{town}_{spawn_index:04}_p{p}"),
    }
}

/// The row of recording `recording`, if it was committed.
pub fn read_row(out: &Path, recording: &str) -> Result<Option<ManifestRow>, DataError> {
    let path = recording_path(out, recording, "csv");
    let Ok(text) = bench_core::fsutil::read_to_string(&path) else {
        return Ok(None);
    };
    let shown = path.display().to_string();
    match parse_manifest(&text, &shown)?.into_iter().next() {
        Some(row) => Ok(Some(row)),
        None => Err(DataError::format(shown, "no row")),
    }
}

/// Write the collection's manifest in `out`: `rows`, all of one kind (route generator or
/// recovery captures: those for which `of_this_kind` holds), with the rows of the other
/// kind the manifest already lists, so either kind of collection may be added to the
/// other.
pub fn write_manifest(
    out: &Path,
    mut rows: Vec<ManifestRow>,
    of_this_kind: impl Fn(&ManifestRow) -> bool,
) -> Result<(), DataError> {
    let path = out.join(MANIFEST_FILE);
    if path.exists() {
        let text =
            bench_core::fsutil::read_to_string(&path).map_err(DataError::io(&path, "read"))?;
        let before = parse_manifest(&text, &path.display().to_string())?;
        rows.extend(before.into_iter().filter(|r| !of_this_kind(r)));
    }
    Ok(bench_core::fsutil::write(
        &path,
        manifest_csv(&rows).as_bytes(),
    )?)
}

/// `manifest.csv` from rows (sorted by recording name).
pub fn manifest_csv(rows: &[ManifestRow]) -> String {
    let mut sorted: Vec<&ManifestRow> = rows.iter().collect();
    sorted.sort_by(|a, b| a.recording.cmp(&b.recording));
    csv_text(sorted.iter().map(|r| r.csv_row()), CsvRow::default())
}

/// The paper's Table "Training set": captures by verified maneuver and windows by direction.
pub fn training_set_table(rows: &[ManifestRow]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let mut towns: Vec<&str> = rows.iter().map(|r| r.town.as_str()).collect();
    towns.dedup();
    let _ = writeln!(
        out,
        "{:<10} {:>5} {:>8} {:>7}   {:<26} {:<34}",
        "town", "recs", "frames", "min", "captures L / S / R", "windows L / S / R"
    );
    let mut line = |label: &str, rs: Vec<&ManifestRow>| {
        let frames: usize = rs.iter().map(|r| r.frames).sum();
        let m = |k: &str| rs.iter().filter(|r| r.verified.to_string() == k).count();
        let w: [usize; 3] = [0, 1, 2].map(|i| rs.iter().map(|r| r.windows[i]).sum());
        let wt = w.iter().sum::<usize>().max(1) as f64;
        let _ = writeln!(
            out,
            "{:<10} {:>5} {:>8} {:>7.1}   {:<26} {:<34}",
            label,
            rs.len(),
            frames,
            frames as f64 * 0.05 / 60.0,
            format!("{} / {} / {}", m("Left"), m("Straight"), m("Right")),
            format!(
                "{:.1} / {:.1} / {:.1} % of {}",
                100.0 * w[0] as f64 / wt,
                100.0 * w[1] as f64 / wt,
                100.0 * w[2] as f64 / wt,
                w.iter().sum::<usize>()
            )
        );
    };
    for t in &towns {
        line(t, rows.iter().filter(|r| r.town == *t).collect());
    }
    line("all", rows.iter().collect());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(name: &str) -> ManifestRow {
        ManifestRow {
            recording: name.into(),
            town: "town-a".into(),
            spawn_index: 7,
            feasible: vec![Maneuver::Left, Maneuver::Right],
            planned: Maneuver::Left,
            verified: Maneuver::Left,
            dpsi0_deg: -1.25,
            lateral_m: 0.125,
            longitudinal_m: -0.5,
            frames: 600,
            attempts: 2,
            windows: [120, 300, 0],
        }
    }

    #[test]
    fn manifest_rows_survive_their_csv_and_bad_lines_are_named() {
        let rows = vec![row("town-a_0007"), row("town-a_0003")];
        let text = manifest_csv(&rows);
        assert!(text.starts_with(MANIFEST_COLUMNS));
        assert!(
            text.contains("town-a_0007,town-a,7,left+right,left,left,-1.250000,0.125000,-0.500000,600,0.500000,2,120,300,0"),
            "{text}"
        );
        let back = parse_manifest(&text, "m.csv").unwrap();
        assert_eq!(
            back,
            vec![rows[1].clone(), rows[0].clone()],
            "sorted by name"
        );
        let bad = text.replacen(",left+right,", ",left+sideways,", 1);
        let e = parse_manifest(&bad, "m.csv").unwrap_err().to_string();
        assert!(e.contains("m.csv") && e.contains("sideways"), "{e}");
        assert_eq!(manifest_csv(&[]), format!("{MANIFEST_COLUMNS}\n"));
        let e = parse_manifest("recording,town\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("re-collect"), "{e}");
    }

    #[test]
    fn an_old_dataset_is_refused_with_the_command_that_makes_a_new_one() {
        let dir = std::env::temp_dir().join(format!("roadtest-format-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // A fresh folder is stamped, then accepted.
        check_format(&dir, true).unwrap();
        check_format(&dir, false).unwrap();
        let stamp = bench_core::fsutil::read_to_string(dir.join(FORMAT_FILE)).unwrap();
        assert!(stamp.contains(FORMAT), "{stamp}");
        // A collection from before the format file (v1: no route, no command).
        std::fs::remove_file(dir.join(FORMAT_FILE)).unwrap();
        std::fs::write(dir.join(MANIFEST_FILE), format!("{MANIFEST_COLUMNS}\n")).unwrap();
        for creating in [false, true] {
            let e = check_format(&dir, creating).unwrap_err().to_string();
            assert!(
                e.contains("predates")
                    && e.contains("route")
                    && e.contains("roadtest collect --out"),
                "{e}"
            );
        }
        let e = crate::batch::read_manifest(&dir).unwrap_err().to_string();
        assert!(e.contains("re-collect"), "{e}");
        std::fs::write(dir.join(FORMAT_FILE), "format = \"roadtest.dataset.v1\"\n").unwrap();
        let e = check_format(&dir, false).unwrap_err().to_string();
        assert!(
            e.contains("key `format`") && e.contains("re-collect"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
