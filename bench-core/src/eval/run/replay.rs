//! Replay records: what an episode did, step by step, small enough to keep for every
//! failed episode (`evaluate --record`) and exact enough to tell whether a re-run drove
//! the same episode (`roadtest replay --check`). Per step: the ego's pose and speed, the
//! action that acted, the other cars' poses and what happened (contacts, leaving the road,
//! an intervention); the cars every [`CAR_EVERY`] steps (2.5 Hz). Stored quantized (1 cm, 1e-4
//! rad, 1 cm/s, 1/255 of a pedal, 1/127 of the steering range; the other cars 5 cm and
//! 1e-3 rad), each pose as the zig-zag
//! varints of its error against a constant-velocity prediction, deflated; beside it a 32-bit digest of the step's exact state (every bit of
//! the poses, the speed and the action), so that a re-run that differs in the last bit
//! shows at the step where it starts to.

use std::io::{Read, Write};

use crate::episode::policy::Action;
use crate::geom::Pose2;

/// What happened in a step, as bits of [`ReplayStep::events`].
pub mod event {
    /// The ego touched a prop.
    pub const PROP_CONTACT: u8 = 1;
    /// The ego touched another car.
    pub const VEHICLE_CONTACT: u8 = 2;
    /// The ego's centre left the driving lanes.
    pub const LEFT_ROAD: u8 = 4;
    /// The safety driver put the car back.
    pub const INTERVENTION: u8 = 8;
}

/// One step of an episode, after the simulator moved.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStep {
    /// The ego's pose.
    pub pose: Pose2,
    /// The ego's speed, m/s.
    pub speed_mps: f64,
    /// The action that acted (clipped to the contract's ranges).
    pub action: Action,
    /// [`event`] bits.
    pub events: u8,
    /// The other cars' poses, on every [`CAR_EVERY`]-th step (empty on the others).
    pub cars: Vec<Pose2>,
    /// 32-bit digest of the exact values above.
    pub digest: u32,
}

impl ReplayStep {
    /// A step with its digest computed over the exact values, `cars` included; the cars'
    /// poses are kept only where `keep_cars` (every [`CAR_EVERY`]-th step: the ones the
    /// file stores).
    pub fn new(
        pose: Pose2,
        speed_mps: f64,
        action: Action,
        events: u8,
        cars: impl Iterator<Item = Pose2> + Clone,
        keep_cars: bool,
    ) -> Self {
        let mut h = crate::seed::Fnv1a::default();
        for p in std::iter::once(pose).chain(cars.clone()) {
            for v in [p.position_m.x, p.position_m.y, p.heading_rad] {
                h = h.bytes(&v.to_bits().to_le_bytes());
            }
        }
        h = h.bytes(&speed_mps.to_bits().to_le_bytes());
        for v in [action.throttle, action.brake, action.steer] {
            h = h.bytes(&v.to_bits().to_le_bytes());
        }
        let h = h.bytes(&[events]).finish();
        Self {
            pose,
            speed_mps,
            action,
            events,
            cars: if keep_cars {
                cars.collect()
            } else {
                Vec::new()
            },
            digest: (h ^ (h >> 32)) as u32,
        }
    }
}

/// An episode's steps.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Replay {
    /// In order, one per simulated step.
    pub steps: Vec<ReplayStep>,
}

/// An episode's replay carried beside its record, never part of it: two records are equal
/// whatever replays they carry, and `episodes.csv` has no column for it.
#[derive(Debug, Clone, Default)]
pub struct Attached(pub Option<std::sync::Arc<Replay>>);

impl PartialEq for Attached {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Where a run directory keeps its replay records.
pub const REPLAYS_DIR: &str = "replays";

/// The replay record of episode `index` in run directory `dir`.
pub fn path(dir: &std::path::Path, index: usize) -> std::path::PathBuf {
    dir.join(REPLAYS_DIR).join(format!("{index:06}.replay"))
}

/// Write `rec`'s replay into `dir/replays/`, atomically (nothing for a record without one).
pub fn write(
    dir: &std::path::Path,
    rec: &crate::eval::EpisodeRecord,
) -> Result<(), crate::eval::RunError> {
    let Some(replay) = &rec.replay.0 else {
        return Ok(());
    };
    let folder = dir.join(REPLAYS_DIR);
    std::fs::create_dir_all(&folder).map_err(|source| crate::eval::RunError::Io {
        path: folder.display().to_string(),
        action: "create",
        source,
    })?;
    Ok(crate::fsutil::write(
        &path(dir, rec.index),
        &replay.encode(),
    )?)
}

/// The other cars are kept every this many steps (2.5 Hz; they drive smoothly along
/// lanes), their exact poses every step in the digests.
pub const CAR_EVERY: usize = 8;

/// The steps between kept car poses in a file of `version` (5 Hz before version 3).
fn car_every(version: u8) -> usize {
    if version < 3 { 4 } else { CAR_EVERY }
}

const MAGIC: &[u8; 8] = b"RTREPLAY";
/// Version 2 keeps the other cars at 5 cm and 1e-3 rad (version 1: 1 cm and 1e-4 rad, as
/// the ego), version 3 at 2.5 Hz (before: 5 Hz): enough to draw and inspect them; their
/// exact poses are in the digests. Every version is still read.
const VERSION: u8 = 3;

/// Why a replay file cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ReplayError(pub String);

fn quantize(v: f64, per_unit: f64) -> i64 {
    (v * per_unit).round() as i64
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_signed(out: &mut Vec<u8>, v: i64) {
    put_varint(out, ((v << 1) ^ (v >> 63)) as u64);
}

/// How finely a pose is stored: steps per metre and per radian.
#[derive(Clone, Copy)]
struct Grain {
    per_m: f64,
    per_rad: f64,
}

/// The ego's grain (every version): 1 cm, 1e-4 rad.
const EGO: Grain = Grain {
    per_m: 100.0,
    per_rad: 1e4,
};

/// The other cars' grain in a file of `version`.
fn car_grain(version: u8) -> Grain {
    if version == 1 {
        EGO
    } else {
        Grain {
            per_m: 20.0,
            per_rad: 1e3,
        }
    }
}

/// The quantized values of a pose at `g`.
fn pose_q(p: &Pose2, g: Grain) -> [i64; 3] {
    [
        quantize(p.position_m.x, g.per_m),
        quantize(p.position_m.y, g.per_m),
        quantize(p.heading_rad, g.per_rad),
    ]
}

/// A pose's quantized values predicted from its last two (constant velocity): what the
/// file holds is the prediction's error, near zero for anything that moves smoothly.
#[derive(Clone, Copy, Default)]
struct Track {
    last: [i64; 3],
    velocity: [i64; 3],
}

impl Track {
    /// The residual of `q`, moving the track on to it.
    fn residual(&mut self, q: [i64; 3]) -> [i64; 3] {
        let r = std::array::from_fn(|k| q[k] - self.last[k] - self.velocity[k]);
        self.advance(q);
        r
    }

    /// The value a residual stands for, moving the track on to it.
    fn value(&mut self, r: [i64; 3]) -> [i64; 3] {
        let q = std::array::from_fn(|k| self.last[k] + self.velocity[k] + r[k]);
        self.advance(q);
        q
    }

    fn advance(&mut self, q: [i64; 3]) {
        self.velocity = std::array::from_fn(|k| q[k] - self.last[k]);
        self.last = q;
    }
}

impl Replay {
    /// The file's bytes.
    pub fn encode(&self) -> Vec<u8> {
        self.encode_as(VERSION)
    }

    /// The file's bytes in format `version` (an older one for the tests that read it).
    fn encode_as(&self, version: u8) -> Vec<u8> {
        let mut body = Vec::new();
        put_varint(&mut body, self.steps.len() as u64);
        let mut ego = Track::default();
        let mut speed = 0i64;
        let mut cars: Vec<Track> = Vec::new();
        for (t, s) in self.steps.iter().enumerate() {
            for r in ego.residual(pose_q(&s.pose, EGO)) {
                put_signed(&mut body, r);
            }
            let v = quantize(s.speed_mps, 100.0);
            put_signed(&mut body, v - speed);
            speed = v;
            let a = &s.action;
            body.push((a.throttle.clamp(0.0, 1.0) * 255.0).round() as u8);
            body.push((a.brake.clamp(0.0, 1.0) * 255.0).round() as u8);
            body.push(((a.steer.clamp(-1.0, 1.0) * 127.0).round() as i8) as u8);
            body.push(s.events);
            body.extend_from_slice(&s.digest.to_le_bytes());
            if !t.is_multiple_of(car_every(version)) {
                continue;
            }
            put_varint(&mut body, s.cars.len() as u64);
            cars.resize(s.cars.len(), Track::default());
            for (c, track) in s.cars.iter().zip(cars.iter_mut()) {
                for r in track.residual(pose_q(c, car_grain(version))) {
                    put_signed(&mut body, r);
                }
            }
        }
        let mut z = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::best());
        // Writing to a Vec cannot fail.
        let _ = z.write_all(&body);
        let packed = z.finish().unwrap_or_default();
        let mut out = MAGIC.to_vec();
        out.push(version);
        out.extend_from_slice(&packed);
        out
    }

    /// Read a file's bytes back (the quantized values, the exact digests); `shown` names
    /// it in errors.
    pub fn decode(bytes: &[u8], shown: &str) -> Result<Self, ReplayError> {
        let bad =
            |what: &str| ReplayError(format!("{shown}: not a roadtest replay record ({what})"));
        if bytes.len() < 9 || &bytes[..8] != MAGIC {
            return Err(bad("no RTREPLAY header"));
        }
        let version = bytes[8];
        if !(1..=VERSION).contains(&version) {
            return Err(bad(&format!(
                "version {version}, this roadtest reads 1 to {VERSION}"
            )));
        }
        let mut body = Vec::new();
        flate2::read::DeflateDecoder::new(&bytes[9..])
            // A record is at most hours of steps; a bomb stops here.
            .take(1 << 30)
            .read_to_end(&mut body)
            .map_err(|e| bad(&format!("deflate: {e}")))?;
        let mut r = Reader { b: &body, at: 0 };
        let n = r.varint().ok_or_else(|| bad("truncated"))? as usize;
        let mut steps = Vec::with_capacity(n.min(1 << 20));
        let (mut ego, mut speed) = (Track::default(), 0i64);
        let mut cars: Vec<Track> = Vec::new();
        let pose = |q: [i64; 3], g: Grain| Pose2 {
            position_m: crate::geom::Point2::new(q[0] as f64 / g.per_m, q[1] as f64 / g.per_m),
            heading_rad: q[2] as f64 / g.per_rad,
        };
        for step in 0..n {
            let t = || bad("truncated");
            let three = |r: &mut Reader| -> Result<[i64; 3], ReplayError> {
                Ok([
                    r.signed().ok_or_else(t)?,
                    r.signed().ok_or_else(t)?,
                    r.signed().ok_or_else(t)?,
                ])
            };
            let ego_q = ego.value(three(&mut r)?);
            speed += r.signed().ok_or_else(t)?;
            let raw = r.bytes(8).ok_or_else(t)?;
            let action = Action {
                throttle: raw[0] as f32 / 255.0,
                brake: raw[1] as f32 / 255.0,
                steer: raw[2] as i8 as f32 / 127.0,
            };
            let events = raw[3];
            let digest = u32::from_le_bytes([raw[4], raw[5], raw[6], raw[7]]);
            let mut poses = Vec::new();
            if step.is_multiple_of(car_every(version)) {
                let m = r.varint().ok_or_else(t)? as usize;
                if m > 10_000 {
                    return Err(bad("more than 10000 cars in a step"));
                }
                cars.resize(m, Track::default());
                poses.reserve(m);
                for track in cars.iter_mut() {
                    poses.push(pose(track.value(three(&mut r)?), car_grain(version)));
                }
            }
            steps.push(ReplayStep {
                pose: pose(ego_q, EGO),
                speed_mps: speed as f64 / 100.0,
                action,
                events,
                cars: poses,
                digest,
            });
        }
        if r.at != body.len() {
            return Err(bad("bytes after the last step"));
        }
        Ok(Self { steps })
    }

    /// The first step at which `other` differs from this record (its exact digest, or the
    /// number of steps), None if every step agrees.
    pub fn first_difference(&self, other: &Self) -> Option<usize> {
        let same = self
            .steps
            .iter()
            .zip(&other.steps)
            .position(|(a, b)| a.digest != b.digest);
        same.or_else(|| {
            (self.steps.len() != other.steps.len())
                .then_some(self.steps.len().min(other.steps.len()))
        })
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.b.get(self.at)?;
            self.at += 1;
            v |= u64::from(byte & 0x7f) << shift;
            if byte < 0x80 {
                return Some(v);
            }
        }
        None
    }

    fn signed(&mut self) -> Option<i64> {
        let z = self.varint()?;
        Some(((z >> 1) as i64) ^ -((z & 1) as i64))
    }

    fn bytes(&mut self, n: usize) -> Option<&[u8]> {
        let out = self.b.get(self.at..self.at + n)?;
        self.at += n;
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Point2;

    fn at(x: f64, y: f64, h: f64) -> Pose2 {
        Pose2 {
            position_m: Point2::new(x, y),
            heading_rad: h,
        }
    }

    fn drive(steps: usize, nudge: f64) -> Replay {
        let steps = (0..steps)
            .map(|t| {
                let s = t as f64 * 0.05;
                let action = Action {
                    throttle: 0.6,
                    brake: 0.0,
                    steer: -0.25,
                };
                let cars = vec![
                    at(50.0 - s * 5.0, 3.5, std::f64::consts::PI),
                    at(-20.0 + s * 7.0, -3.5, 0.0),
                ];
                let events = if t == 30 { event::PROP_CONTACT } else { 0 };
                ReplayStep::new(
                    at(s * 8.0 + nudge, 1.0, 0.01 * s),
                    8.0,
                    action,
                    events,
                    cars.into_iter(),
                    t.is_multiple_of(CAR_EVERY),
                )
            })
            .collect();
        Replay { steps }
    }

    #[test]
    fn a_record_reads_back_quantized_with_its_exact_digests() {
        let r = drive(1200, 0.0);
        let bytes = r.encode();
        let back = Replay::decode(&bytes, "r.replay").unwrap();
        assert_eq!(back.steps.len(), 1200);
        for (a, b) in r.steps.iter().zip(&back.steps) {
            assert_eq!(a.digest, b.digest);
            assert!((a.pose.position_m.x - b.pose.position_m.x).abs() <= 0.005);
            assert!((a.pose.heading_rad - b.pose.heading_rad).abs() <= 5e-5);
            assert_eq!(a.events, b.events);
            assert!((a.action.steer - b.action.steer).abs() <= 0.5 / 127.0);
            assert_eq!(a.cars.len(), b.cars.len());
            for (ca, cb) in a.cars.iter().zip(&b.cars) {
                assert!((ca.position_m - cb.position_m).norm() <= 0.025 * 2f64.sqrt());
                assert!((ca.heading_rad - cb.heading_rad).abs() <= 5e-4);
            }
        }
        assert_eq!(r.first_difference(&back), None);
        // A version-1 file (cars at the ego's grain) still reads, its cars finer.
        let old = Replay::decode(&r.encode_as(1), "old.replay").unwrap();
        assert_eq!(r.first_difference(&old), None);
        for (a, b) in r.steps.iter().zip(&old.steps) {
            for (ca, cb) in a.cars.iter().zip(&b.cars) {
                assert!((ca.position_m - cb.position_m).norm() <= 0.005 * 2f64.sqrt());
            }
        }
        // A minute of driving with two cars, well under 20 KB.
        assert!(bytes.len() < 20_000, "{} bytes", bytes.len());
    }

    #[test]
    fn a_last_bit_difference_is_found_at_its_step_and_bad_files_are_named() {
        let a = drive(100, 0.0);
        let mut b = a.clone();
        let s = &b.steps[40];
        b.steps[40] = ReplayStep::new(
            Pose2 {
                position_m: Point2::new(
                    f64::from_bits(s.pose.position_m.x.to_bits() + 1),
                    s.pose.position_m.y,
                ),
                ..s.pose
            },
            s.speed_mps,
            s.action,
            s.events,
            s.cars.iter().copied(),
            true,
        );
        assert_eq!(a.first_difference(&b), Some(40));
        let mut short = a.clone();
        short.steps.truncate(60);
        assert_eq!(a.first_difference(&short), Some(60));
        for (bytes, says) in [
            (b"nonsense".to_vec(), "header"),
            ([&MAGIC[..], &[9]].concat(), "version 9"),
            ([&MAGIC[..], &[VERSION, 1, 2, 3]].concat(), "deflate"),
            (a.encode()[..a.encode().len() - 3].to_vec(), "r.replay"),
        ] {
            let e = Replay::decode(&bytes, "r.replay").unwrap_err().to_string();
            assert!(e.contains("r.replay") && e.contains(says), "{e}");
        }
    }
}
