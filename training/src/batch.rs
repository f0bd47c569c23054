//! The dataset in memory and the batches the trainer feeds the model.
//!
//! A batch is a list of windows; every distinct frame they cover is converted once (RGB to
//! planar f32 in [0, 1], LiDAR to planar f32) and `gather` says which frame fills which
//! window slot. Batches are drawn as runs of consecutive windows of a recording
//! ([`Sampler`]), so five-frame windows that overlap share most of their frames: a run of
//! `n` windows needs `n + 4` frames instead of `5 n`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use safetensors::{Dtype, SafeTensors};

use crate::dataset::{self, MANIFEST_FILE, ManifestRow, RECORDINGS_DIR};
use crate::error::DataError;

/// Frames per window: the contract's history.
pub const K: usize = bench_core::contract::HISTORY_K;
/// Camera pixels per side.
pub const RGB_PX: usize = bench_core::contract::CAMERA_OBS_PX;
/// BEV cells per side.
pub const BEV_PX: usize = bench_core::contract::BEV_CELLS;
/// Waypoint values per frame (25 x 3); the route input has the same layout.
pub const WAYPOINT_FEATURES: usize = bench_core::contract::WAYPOINTS * 3;
/// Command values per frame (one-hot).
pub const COMMAND_FEATURES: usize = bench_core::contract::COMMANDS;
/// Telemetry values per frame.
pub const TELEMETRY_FEATURES: usize = bench_core::contract::TELEMETRY_FEATURES;
use crate::holdout::{WindowRef, decode_directions};
use crate::windows::Direction;

/// One recording's frames, as stored.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Frames recorded.
    pub frames: usize,
    /// `[frames, 96, 96, 3]`, 0..=255.
    pub rgb: Vec<u8>,
    /// `[frames, 64, 64]`.
    pub lidar: Vec<f32>,
    /// `[frames, 5]`.
    pub telemetry: Vec<f32>,
    /// `[frames, 25, 3]`.
    pub waypoints: Vec<f32>,
    /// `[frames, 25, 3]`, along the route.
    pub route: Vec<f32>,
    /// `[frames, 4]`, one-hot.
    pub command: Vec<f32>,
    /// `[frames, 3]`: throttle, brake, steer.
    pub actions: Vec<f32>,
    /// Per-frame direction labels.
    pub directions: Vec<Direction>,
}

/// A dataset folder's manifest and the recordings it lists.
#[derive(Debug)]
pub struct Dataset {
    /// The dataset folder.
    pub dir: PathBuf,
    /// Its manifest rows.
    pub rows: Vec<ManifestRow>,
    /// The recordings, in manifest order.
    pub recordings: Vec<Recording>,
}

/// The rows of `DIR/manifest.csv`.
pub fn read_manifest(dir: &Path) -> Result<Vec<ManifestRow>, DataError> {
    let path = dir.join(MANIFEST_FILE);
    if path.exists() {
        crate::dataset::check_format(dir, false)?;
    }
    let text = bench_core::fsutil::read_to_string(&path).map_err(|e| {
        DataError::format(
            path.display(),
            format!(
                "cannot read the dataset manifest ({e}); make one with `roadtest collect --out {}`",
                dir.display()
            ),
        )
    })?;
    let src = path.display().to_string();
    let rows = crate::dataset::parse_manifest(&text, &src)?;
    if rows.is_empty() {
        return Err(DataError::format(src, "lists no recordings"));
    }
    Ok(rows)
}

fn tensor<'a>(
    st: &'a SafeTensors<'a>,
    path: &Path,
    name: &str,
    dtype: Dtype,
    shape: &[usize],
) -> Result<&'a [u8], DataError> {
    let t = st
        .tensor(name)
        .map_err(|e| DataError::format(path.display(), format!("tensor `{name}`: {e}")))?;
    if t.dtype() != dtype || t.shape() != shape {
        return Err(DataError::format(
            path.display(),
            format!(
                "tensor `{name}` is {:?} {:?}; expected {dtype:?} {shape:?}",
                t.dtype(),
                t.shape()
            ),
        ));
    }
    Ok(t.data())
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Read one recording file, checking every tensor's dtype and shape against its row.
pub fn load_recording(dir: &Path, row: &ManifestRow) -> Result<Recording, DataError> {
    let path = dir
        .join(RECORDINGS_DIR)
        .join(format!("{}.safetensors", row.recording));
    let bytes = bench_core::fsutil::read(&path).map_err(DataError::io(&path, "read"))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| DataError::format(path.display(), format!("not a safetensors file: {e}")))?;
    let n = row.frames;
    // Each tensor as the dataset's one layout declares it.
    let get = |name: &str| {
        let (dtype, shape) = dataset::tensor_shape(name, n);
        tensor(&st, &path, name, dtype, &shape)
    };
    let directions = decode_directions(get("direction")?, &path)?;
    Ok(Recording {
        frames: n,
        rgb: get("rgb")?.to_vec(),
        lidar: f32s(get("lidar")?),
        telemetry: f32s(get("telemetry")?),
        waypoints: f32s(get("waypoints")?),
        route: f32s(get("route")?),
        command: f32s(get("command")?),
        actions: f32s(get("actions")?),
        directions,
    })
}

impl Dataset {
    /// Load the recordings `which` (indices into the manifest) of a dataset folder, in
    /// parallel. Recordings not chosen stay empty (zero frames).
    pub fn open(dir: &Path, rows: Vec<ManifestRow>, which: &[usize]) -> Result<Self, DataError> {
        let loaded: Vec<(usize, Recording)> = which
            .par_iter()
            .map(|&i| load_recording(dir, &rows[i]).map(|r| (i, r)))
            .collect::<Result<_, _>>()?;
        let mut recordings = vec![Recording::default(); rows.len()];
        for (i, r) in loaded {
            recordings[i] = r;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            rows,
            recordings,
        })
    }

    /// Per recording, its per-frame direction labels.
    pub fn labels(&self) -> Vec<Vec<Direction>> {
        self.recordings
            .iter()
            .map(|r| r.directions.clone())
            .collect()
    }

    /// The expert's action at a window's last frame: the target.
    pub fn target(&self, w: &WindowRef) -> [f32; 3] {
        let a = &self.recordings[w.recording].actions[w.window.end * 3..][..3];
        [a[0], a[1], a[2]]
    }
}

/// Model inputs of a list of windows, laid out for [`crate::model::Model::forward`].
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Windows in the batch.
    pub windows: usize,
    /// Distinct frames encoded.
    pub frames: usize,
    /// [frames, 3, 96, 96] in [0, 1] (empty if RGB is off).
    pub rgb: Vec<f32>,
    /// [frames, 1, 64, 64] (empty if LiDAR is off).
    pub lidar: Vec<f32>,
    /// Window slot (w * K + t) -> distinct frame.
    pub gather: Vec<i64>,
    /// [windows, K, 5].
    pub telemetry: Vec<f32>,
    /// [windows, K, 75].
    pub waypoints: Vec<f32>,
    /// [windows, K, 75].
    pub route: Vec<f32>,
    /// [windows, K, 4].
    pub command: Vec<f32>,
    /// [windows, 3].
    pub target: Vec<f32>,
}

/// Which image inputs a batch must carry.
#[derive(Debug, Clone, Copy)]
pub struct Images {
    /// Carry RGB frames.
    pub rgb: bool,
    /// Carry LiDAR frames.
    pub lidar: bool,
}

/// The batch of windows `ws`, each distinct frame encoded once.
pub fn build(ds: &Dataset, ws: &[WindowRef], images: Images) -> Batch {
    let mut b = Batch {
        windows: ws.len(),
        ..Batch::default()
    };
    let mut index: HashMap<(usize, usize), i64> = HashMap::new();
    let mut distinct: Vec<(usize, usize)> = Vec::new();
    for w in ws {
        let rec = &ds.recordings[w.recording];
        for f in window_frames(w.window.end) {
            let id = *index.entry((w.recording, f)).or_insert_with(|| {
                distinct.push((w.recording, f));
                distinct.len() as i64 - 1
            });
            b.gather.push(id);
            b.telemetry
                .extend_from_slice(&rec.telemetry[f * TELEMETRY_FEATURES..][..TELEMETRY_FEATURES]);
            b.waypoints
                .extend_from_slice(&rec.waypoints[f * WAYPOINT_FEATURES..][..WAYPOINT_FEATURES]);
            b.route
                .extend_from_slice(&rec.route[f * WAYPOINT_FEATURES..][..WAYPOINT_FEATURES]);
            b.command
                .extend_from_slice(&rec.command[f * COMMAND_FEATURES..][..COMMAND_FEATURES]);
        }
        b.target.extend_from_slice(&ds.target(w));
    }
    b.frames = distinct.len();
    let plane = RGB_PX * RGB_PX;
    if images.rgb {
        b.rgb = vec![0f32; b.frames * 3 * plane];
        for (i, &(r, f)) in distinct.iter().enumerate() {
            let src = &ds.recordings[r].rgb[f * plane * 3..][..plane * 3];
            let dst = &mut b.rgb[i * 3 * plane..][..3 * plane];
            for (p, px) in src.chunks_exact(3).enumerate() {
                for c in 0..3 {
                    dst[c * plane + p] = px[c] as f32 / 255.0;
                }
            }
        }
    }
    if images.lidar {
        let cells = BEV_PX * BEV_PX;
        b.lidar.reserve(b.frames * cells);
        for &(r, f) in &distinct {
            b.lidar
                .extend_from_slice(&ds.recordings[r].lidar[f * cells..][..cells]);
        }
    }
    b
}

/// One window in the observation contract's layout at batch 1 (channels-last, RGB in
/// [0, 1]): `(input name, shape, values)` for rgb, lidar, telemetry, waypoints. The
/// export's parity check feeds these to the evaluation engine.
pub fn contract_inputs(ds: &Dataset, w: &WindowRef) -> Vec<(&'static str, Vec<usize>, Vec<f32>)> {
    let rec = &ds.recordings[w.recording];
    let frames = window_frames(w.window.end);
    let (rgb_n, bev_n) = (RGB_PX * RGB_PX * 3, BEV_PX * BEV_PX);
    let take = |f: &dyn Fn(usize) -> Vec<f32>| frames.clone().flat_map(f).collect::<Vec<f32>>();
    vec![
        (
            "rgb",
            vec![1, K, RGB_PX, RGB_PX, 3],
            take(&|f| {
                rec.rgb[f * rgb_n..][..rgb_n]
                    .iter()
                    .map(|&b| b as f32 / 255.0)
                    .collect()
            }),
        ),
        (
            "lidar",
            vec![1, K, BEV_PX, BEV_PX, 1],
            take(&|f| rec.lidar[f * bev_n..][..bev_n].to_vec()),
        ),
        (
            "telemetry",
            vec![1, K, TELEMETRY_FEATURES],
            take(&|f| rec.telemetry[f * TELEMETRY_FEATURES..][..TELEMETRY_FEATURES].to_vec()),
        ),
        (
            "waypoints",
            vec![1, K, 25, 3],
            take(&|f| rec.waypoints[f * WAYPOINT_FEATURES..][..WAYPOINT_FEATURES].to_vec()),
        ),
        (
            "route",
            vec![1, K, 25, 3],
            take(&|f| rec.route[f * WAYPOINT_FEATURES..][..WAYPOINT_FEATURES].to_vec()),
        ),
        (
            "command",
            vec![1, K, COMMAND_FEATURES],
            take(&|f| rec.command[f * COMMAND_FEATURES..][..COMMAND_FEATURES].to_vec()),
        ),
    ]
}

/// The K frames of the window ending at frame `end`, oldest first. Windows that end
/// before frame K - 1 repeat frame 0, exactly as the deployment loop fills its history
/// after a reset or an intervention, so the policy is trained on the at-rest restart it
/// meets whenever the safety driver puts it back.
pub fn window_frames(end: usize) -> impl Iterator<Item = usize> + Clone {
    (0..K).map(move |t| (end + t + 1).saturating_sub(K))
}

/// Draws training batches: each recording's windows cut into runs of `run` consecutive
/// windows, the runs shuffled each epoch (ChaCha8 seeded by seed and epoch), and batches
/// filled from the shuffled runs in order.
pub struct Sampler {
    runs: Vec<Vec<WindowRef>>,
    seed: u64,
    /// Epochs drawn so far.
    pub epoch: u64,
    order: Vec<usize>,
    at: (usize, usize),
}

impl Sampler {
    /// A sampler over `windows` in runs of `run`, shuffled from `seed`.
    pub fn new(windows: &[WindowRef], run: usize, seed: u64) -> Self {
        let mut runs: Vec<Vec<WindowRef>> = Vec::new();
        for w in windows {
            match runs.last_mut() {
                Some(last) if last.len() < run.max(1) && last[0].recording == w.recording => {
                    last.push(*w)
                }
                _ => runs.push(vec![*w]),
            }
        }
        let mut s = Self {
            runs,
            seed,
            epoch: 0,
            order: vec![],
            at: (0, 0),
        };
        s.shuffle();
        s
    }

    fn shuffle(&mut self) {
        self.order = (0..self.runs.len()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(bench_core::seed::stream(self.seed, self.epoch));
        self.order.shuffle(&mut rng);
        self.at = (0, 0);
    }

    /// The next `n` windows; an epoch ends inside a batch when the runs are used up.
    pub fn next_batch(&mut self, n: usize) -> Vec<WindowRef> {
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            if self.at.0 == self.order.len() {
                self.epoch += 1;
                self.shuffle();
            }
            let run = &self.runs[self.order[self.at.0]];
            let take = (n - out.len()).min(run.len() - self.at.1);
            out.extend_from_slice(&run[self.at.1..self.at.1 + take]);
            self.at.1 += take;
            if self.at.1 == run.len() {
                self.at = (self.at.0 + 1, 0);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::windows::Window;

    fn recording(frames: usize) -> Recording {
        Recording {
            frames,
            rgb: (0..frames * RGB_PX * RGB_PX * 3)
                .map(|i| (i % 251) as u8)
                .collect(),
            lidar: (0..frames * BEV_PX * BEV_PX).map(|i| i as f32).collect(),
            telemetry: (0..frames * 5).map(|i| i as f32).collect(),
            waypoints: (0..frames * 75).map(|i| i as f32).collect(),
            route: (0..frames * 75).map(|i| -(i as f32)).collect(),
            command: (0..frames * 4).map(|i| (i % 4) as f32).collect(),
            actions: (0..frames * 3).map(|i| i as f32).collect(),
            directions: vec![Direction::Straight; frames],
        }
    }

    fn w(recording: usize, end: usize) -> WindowRef {
        WindowRef {
            recording,
            window: Window {
                end,
                direction: Direction::Straight,
            },
        }
    }

    #[test]
    fn early_windows_repeat_the_first_frame_as_the_deployment_history_does() {
        assert_eq!(window_frames(2).collect::<Vec<_>>(), vec![0, 0, 0, 1, 2]);
        assert_eq!(window_frames(0).collect::<Vec<_>>(), vec![0; 5]);
        assert_eq!(window_frames(9).collect::<Vec<_>>(), vec![5, 6, 7, 8, 9]);
        let ds = Dataset {
            dir: PathBuf::new(),
            rows: vec![],
            recordings: vec![recording(6)],
        };
        let images = Images {
            rgb: false,
            lidar: false,
        };
        let b = build(&ds, &[w(0, 1)], images);
        assert_eq!(b.frames, 2, "frames 0 and 1 once each");
        assert_eq!(b.gather, vec![0, 0, 0, 0, 1]);
        // Route and command ride along per window slot, like telemetry.
        assert_eq!(&b.command[16..20], &[0.0, 1.0, 2.0, 3.0]);
        assert_eq!(b.route.len(), 5 * 75);
        assert_eq!(b.route[4 * 75 + 1], -76.0, "frame 1, value 1");
    }

    #[test]
    fn overlapping_windows_share_frames_and_gather_them_in_order() {
        let ds = Dataset {
            dir: PathBuf::new(),
            rows: vec![],
            recordings: vec![recording(12), recording(12)],
        };
        let b = build(
            &ds,
            &[w(0, 4), w(0, 5), w(1, 4)],
            Images {
                rgb: true,
                lidar: true,
            },
        );
        // Windows 0..=4 and 1..=5 of recording 0 need frames 0..=5; recording 1's 0..=4.
        assert_eq!(b.frames, 11);
        assert_eq!(&b.gather[..10], &[0, 1, 2, 3, 4, 1, 2, 3, 4, 5]);
        assert_eq!(&b.gather[10..], &[6, 7, 8, 9, 10]);
        // Target = the action of the window's last frame (frame 5 of recording 0: 15..18).
        assert_eq!(&b.target[3..6], &[15.0, 16.0, 17.0]);
        // Planar RGB: frame 0, channel 1, pixel 0 is byte 1 of the interleaved image.
        assert_eq!(b.rgb[RGB_PX * RGB_PX], 1.0 / 255.0);
        // Telemetry of window 1, slot 0 = frame 1 of recording 0.
        assert_eq!(&b.telemetry[25..30], &[5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(b.lidar.len(), 11 * BEV_PX * BEV_PX);
        let no_images = build(
            &ds,
            &[w(0, 4)],
            Images {
                rgb: false,
                lidar: false,
            },
        );
        assert!(no_images.rgb.is_empty() && no_images.lidar.is_empty());
    }

    #[test]
    fn the_sampler_covers_every_window_once_per_epoch_in_runs() {
        let ws: Vec<WindowRef> = (4..24)
            .map(|e| w(0, e))
            .chain((4..10).map(|e| w(1, e)))
            .collect();
        let mut s = Sampler::new(&ws, 4, 7);
        let mut seen: Vec<(usize, usize)> = Vec::new();
        for _ in 0..(26 / 2) {
            seen.extend(s.next_batch(2).iter().map(|x| (x.recording, x.window.end)));
        }
        assert_eq!(s.epoch, 0);
        let mut sorted = seen.clone();
        sorted.sort();
        let mut want: Vec<(usize, usize)> =
            ws.iter().map(|x| (x.recording, x.window.end)).collect();
        want.sort();
        assert_eq!(sorted, want, "each window exactly once per epoch");
        // Runs never mix recordings, and the same seed gives the same order.
        let again: Vec<_> = {
            let mut s2 = Sampler::new(&ws, 4, 7);
            (0..13)
                .flat_map(|_| s2.next_batch(2))
                .map(|x| (x.recording, x.window.end))
                .collect()
        };
        assert_eq!(again, seen);
        s.next_batch(1);
        assert_eq!(s.epoch, 1);
    }
}
