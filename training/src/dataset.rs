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
//! | `actions` | F32 | [frames, 3] (throttle, brake, steer; steer positive = right) |
//! | `direction` | U8 | [frames] (0 left, 1 straight, 2 right; the paper's 0.08 rule) |
//!
//! The file's metadata key `manifest` repeats the manifest header and row, so a
//! recording describes itself.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use bench_core::fsutil::write_atomic;
use bench_core::world::map::Maneuver;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, serialize};

use crate::capture::Capture;
use crate::windows::{Direction, windows};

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
    pub fn of(town: &str, c: &Capture, feasible: &[Maneuver], attempts: usize) -> Self {
        let mut counts = [0usize; 3];
        for w in windows(&directions(&c.actions)) {
            counts[w.direction as usize] += 1;
        }
        Self {
            recording: format!("{town}_{:04}", c.spawn_index),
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

    /// The row as a manifest line.
    pub fn to_csv(&self) -> String {
        format!(
            "{},{},{},{},{},{},{:.6},{:.6},{:.6},{},{:.6},{},{},{},{}",
            self.recording,
            self.town,
            self.spawn_index,
            names(&self.feasible),
            names(&[self.planned]),
            names(&[self.verified]),
            self.dpsi0_deg,
            self.lateral_m,
            self.longitudinal_m,
            self.frames,
            self.frames as f64 * 0.05 / 60.0,
            self.attempts,
            self.windows[0],
            self.windows[1],
            self.windows[2]
        )
    }

    /// Parse a manifest line; `source` names it in errors.
    pub fn from_csv(line: &str, source: &str) -> Result<Self, String> {
        let f: Vec<&str> = line.split(',').collect();
        let bad = |col: &str| format!("{source}: column {col}: cannot read {line:?}");
        if f.len() != MANIFEST_COLUMNS.split(',').count() {
            return Err(bad("(count)"));
        }
        let man = |s: &str, col: &str| -> Result<Vec<Maneuver>, String> {
            s.split('+')
                .map(|m| m.parse::<Maneuver>().map_err(|_| bad(col)))
                .collect()
        };
        let num = |i: usize, col: &str| f[i].parse::<f64>().map_err(|_| bad(col));
        let int = |i: usize, col: &str| f[i].parse::<usize>().map_err(|_| bad(col));
        Ok(Self {
            recording: f[0].into(),
            town: f[1].into(),
            spawn_index: int(2, "spawn_index")?,
            feasible: man(f[3], "feasible")?,
            planned: man(f[4], "planned")?[0],
            verified: man(f[5], "verified")?[0],
            dpsi0_deg: num(6, "dpsi0_deg")?,
            lateral_m: num(7, "lateral_m")?,
            longitudinal_m: num(8, "longitudinal_m")?,
            frames: int(9, "frames")?,
            attempts: int(11, "attempts")?,
            windows: [
                int(12, "windows_left")?,
                int(13, "windows_straight")?,
                int(14, "windows_right")?,
            ],
        })
    }
}

fn recording_path(out: &Path, recording: &str, ext: &str) -> PathBuf {
    out.join(RECORDINGS_DIR).join(format!("{recording}.{ext}"))
}

fn view(dtype: Dtype, shape: Vec<usize>, data: &[u8]) -> Result<TensorView<'_>, String> {
    TensorView::new(dtype, shape, data).map_err(|e| e.to_string())
}

fn le_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Write a capture's tensors as a candidate (not yet part of the dataset).
pub fn write_candidate(out: &Path, row: &ManifestRow, c: &Capture) -> Result<PathBuf, String> {
    let n = c.frames;
    let (lidar, tel, wp, act) = (
        le_bytes(&c.lidar),
        le_bytes(&c.telemetry),
        le_bytes(&c.waypoints),
        le_bytes(&c.actions),
    );
    let dir: Vec<u8> = directions(&c.actions).iter().map(|d| *d as u8).collect();
    let tensors = vec![
        ("rgb", view(Dtype::U8, vec![n, 96, 96, 3], &c.rgb)?),
        ("lidar", view(Dtype::F32, vec![n, 64, 64, 1], &lidar)?),
        ("telemetry", view(Dtype::F32, vec![n, 5], &tel)?),
        ("waypoints", view(Dtype::F32, vec![n, 25, 3], &wp)?),
        ("actions", view(Dtype::F32, vec![n, 3], &act)?),
        ("direction", view(Dtype::U8, vec![n], &dir)?),
    ];
    // One metadata key: safetensors writes a map's keys in hash order, and the file must
    // be the same bytes on every run.
    let meta: HashMap<String, String> = HashMap::from([(
        "manifest".to_string(),
        format!("{MANIFEST_COLUMNS}\n{}", row.to_csv()),
    )]);
    let bytes = serialize(tensors, Some(meta)).map_err(|e| format!("{}: {e}", row.recording))?;
    let path = recording_path(out, &row.recording, "candidate");
    write_atomic(&path, &bytes).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    Ok(path)
}

/// Make a candidate part of the dataset: the tensors under their final name, then the row.
pub fn commit_candidate(out: &Path, candidate: &Path, row: &ManifestRow) -> Result<(), String> {
    let final_path = recording_path(out, &row.recording, "safetensors");
    std::fs::rename(candidate, &final_path)
        .map_err(|e| format!("{}: {e}", final_path.display()))?;
    let row_path = recording_path(out, &row.recording, "csv");
    write_atomic(
        &row_path,
        format!("{MANIFEST_COLUMNS}\n{}\n", row.to_csv()).as_bytes(),
    )
    .map_err(|e| format!("{}: cannot write: {e}", row_path.display()))
}

/// The row of a finished recording, if it exists.
pub fn read_row(out: &Path, town: &str, spawn_index: usize) -> Result<Option<ManifestRow>, String> {
    let path = recording_path(out, &format!("{town}_{spawn_index:04}"), "csv");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let line = text
        .lines()
        .nth(1)
        .ok_or_else(|| format!("{}: no row", path.display()))?;
    ManifestRow::from_csv(line, &path.display().to_string()).map(Some)
}

/// `manifest.csv` from rows (sorted by recording name).
pub fn manifest_csv(rows: &[ManifestRow]) -> String {
    let mut sorted: Vec<&ManifestRow> = rows.iter().collect();
    sorted.sort_by(|a, b| a.recording.cmp(&b.recording));
    let mut out = format!("{MANIFEST_COLUMNS}\n");
    for r in sorted {
        out.push_str(&r.to_csv());
        out.push('\n');
    }
    out
}
