//! One episode's record: what identifies it, its raw counts and its per-episode metrics,
//! as one `episodes.csv` row. The struct *is* the row: its fields, in order, are the
//! columns (serde through the `csv` crate). A per-episode metric is one field here and its
//! computation (in [`EpisodeRecord::finish`] for derived values, in the runner for
//! counts); reading and writing follow from the declaration.
//!
//! Derived columns are written but never read: reading recomputes them from the raw
//! columns, so a single run, a resumed run and merged shards aggregate the same numbers.
//! Floats are written with six fixed decimals (bytes independent of float printing); a
//! value that is not a number is written empty, an infinite one `inf`.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::outcome::{CollisionKind, FailureCause, Outcome};
use super::protocol::{EpisodeSpec, Protocol};
use crate::eval::statistics::metrics;

/// Fixed six decimals (so CSV bytes do not depend on float printing); `inf` if infinite,
/// empty if not a number.
pub fn f6(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else if v.is_infinite() {
        // pandas and Rust both read `inf` back as infinity (km per intervention with none).
        if v > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        String::new()
    }
}

/// Serialise with [`f6`] (a serde `serialize_with` for float columns).
pub fn ser_f6<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&f6(*v))
}

pub(crate) fn ser_opt_f6<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&v.map(f6).unwrap_or_default())
}

fn ser_opt_bit<S: Serializer>(v: &Option<bool>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(match v {
        Some(true) => "1",
        Some(false) => "0",
        None => "",
    })
}

fn de_opt_bit<'de, D: Deserializer<'de>>(d: D) -> Result<Option<bool>, D::Error> {
    match String::deserialize(d)?.as_str() {
        "" => Ok(None),
        "1" => Ok(Some(true)),
        "0" => Ok(Some(false)),
        other => Err(serde::de::Error::custom(format!(
            "expected 1, 0 or empty, found {other:?}"
        ))),
    }
}

/// One episode: identity, raw measurements, derived metrics, outcome.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Position in the protocol's episode list.
    #[serde(rename = "episode")]
    pub index: usize,
    /// The protocol's name.
    pub protocol: String,
    /// The town (built-in name or map file stem).
    pub town: String,
    /// The summary group: the town, or the recovery offset.
    pub condition: String,
    /// Route index within the town's route set.
    pub route: usize,
    /// The protocol seed.
    pub seed: u64,
    /// Recovery lateral offset, m, positive to the right.
    #[serde(serialize_with = "ser_opt_f6")]
    pub dy_m: Option<f64>,
    /// Recovery heading offset, deg, positive to the right.
    #[serde(serialize_with = "ser_opt_f6")]
    pub dpsi_deg: Option<f64>,
    /// Simulation steps driven (50 ms each).
    pub steps: u64,
    /// Derived: steps x 50 ms.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub duration_s: f64,
    /// The route's length.
    #[serde(serialize_with = "ser_f6")]
    pub route_length_m: f64,
    /// Arc length of the route progressed (the whole route when completed).
    #[serde(serialize_with = "ser_f6")]
    pub progress_m: f64,
    /// Arc length of the route progressed before the first intervention (all of
    /// `progress_m` when there was none): where a CARLA route would have ended, since
    /// CARLA ends a route at its first deviation or block.
    #[serde(serialize_with = "ser_f6")]
    pub progress_unassisted_m: f64,
    /// Derived: CARLA's route completion, progress before the first intervention / route
    /// length, in [0, 1].
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub route_completion: f64,
    /// Derived: route completion with the safety driver, all progress / route length (it
    /// keeps counting after every intervention), in [0, 1].
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub route_completion_assisted: f64,
    /// Distance the vehicle centre travelled.
    #[serde(serialize_with = "ser_f6")]
    pub distance_km: f64,
    /// Derived: every contact start, with props and with vehicles (CARLA's sense of
    /// "collisions"); the by-kind counts follow.
    #[serde(skip_deserializing)]
    pub collisions: u64,
    /// Contact starts with buildings.
    pub collisions_building: u64,
    /// Contact starts with walls.
    pub collisions_wall: u64,
    /// Contact starts with poles.
    pub collisions_pole: u64,
    /// Contact starts with trees.
    pub collisions_tree: u64,
    /// Contact starts with props before the first intervention (all of them when there
    /// was none), the collision that called the safety driver included.
    pub collisions_unassisted: u64,
    /// Derived: contact starts with other vehicles.
    #[serde(skip_deserializing)]
    pub collisions_vehicle: u64,
    /// Contact starts with a vehicle the ego drove into (one ahead, one it turned into).
    #[serde(default)]
    pub collisions_vehicle_ego_into: u64,
    /// Contact starts with a vehicle that drove into the ego.
    #[serde(default)]
    pub collisions_vehicle_into_ego: u64,
    /// Contact starts with vehicles before the first intervention (all of them when
    /// there was none).
    #[serde(default)]
    pub collisions_vehicle_unassisted: u64,
    /// Transitions of the vehicle centre out of the driving lanes.
    pub off_road_events: u64,
    /// Distance the vehicle centre travelled outside the driving lanes, m (empty in runs
    /// recorded before roadtest measured it).
    #[serde(default, serialize_with = "ser_opt_f6")]
    pub off_road_m: Option<f64>,
    /// Derived: safety-driver interventions of any cause.
    #[serde(skip_deserializing)]
    pub interventions: u64,
    /// Interventions after a collision.
    pub interventions_collision: u64,
    /// Interventions after too long off the road.
    pub interventions_off_road: u64,
    /// Interventions after standing still too long.
    pub interventions_stuck: u64,
    /// Interventions after leaving the route.
    pub interventions_deviation: u64,
    /// What called the safety driver first (empty: nobody did).
    pub first_intervention: Option<FailureCause>,
    /// Derived: collisions (props and vehicles) per km driven.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub collisions_per_km: f64,
    /// Derived: vehicle collisions per km driven.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub collisions_vehicle_per_km: f64,
    /// Derived: off-road events per km driven.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub off_road_events_per_km: f64,
    /// Derived: interventions per km driven.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub interventions_per_km: f64,
    /// Derived: PilotNet's autonomy, 1 - interventions x 6 s / elapsed.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub autonomy: f64,
    /// Derived: CARLA's driving score, route completion x 0.65^prop collisions x
    /// 0.60^vehicle collisions before the first intervention.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub driving_score: f64,
    /// Derived: driving score with the safety driver, assisted route completion x
    /// 0.65^all prop collisions x 0.60^all vehicle collisions.
    #[serde(serialize_with = "ser_f6", skip_deserializing)]
    pub driving_score_assisted: f64,
    /// Steps whose action lay outside the contract's ranges and was clipped before it
    /// actuated (throttle and brake to [0, 1], steer to [-1, 1]).
    pub clamped_steps: u64,
    /// Recovery trials: whether the car recovered (empty for route episodes).
    #[serde(serialize_with = "ser_opt_bit", deserialize_with = "de_opt_bit")]
    pub recovered: Option<bool>,
    /// Recovery trials: when the held stretch began, s.
    #[serde(serialize_with = "ser_opt_f6")]
    pub time_to_recover_s: Option<f64>,
    /// How the episode ended.
    pub outcome: Outcome,
    /// Why a policy failed (empty otherwise).
    pub failure_reason: String,
    /// What the episode did, step by step (a run just made; none read back from CSV).
    #[serde(skip)]
    pub replay: super::replay::Attached,
}

impl EpisodeRecord {
    /// A record of `spec` with nothing measured yet (outcome: timeout).
    pub fn new(protocol: &Protocol, spec: &EpisodeSpec, route_length_m: f64) -> Self {
        let mut r = Self {
            index: spec.index,
            protocol: protocol.protocol.name.clone(),
            town: spec.town.clone(),
            condition: spec.condition(),
            route: spec.route,
            seed: spec.seed,
            dy_m: spec.offset.map(|o| o.0),
            dpsi_deg: spec.offset.map(|o| o.1),
            route_length_m,
            ..Self::default()
        };
        r.finish();
        r
    }

    /// The count of contact starts with `kind`.
    pub fn collisions_with(&mut self, kind: CollisionKind) -> &mut u64 {
        match kind {
            CollisionKind::Building => &mut self.collisions_building,
            CollisionKind::Wall => &mut self.collisions_wall,
            CollisionKind::Pole => &mut self.collisions_pole,
            CollisionKind::Tree => &mut self.collisions_tree,
        }
    }

    /// The count of interventions after `cause`.
    pub fn interventions_after(&mut self, cause: FailureCause) -> &mut u64 {
        match cause {
            FailureCause::Collision => &mut self.interventions_collision,
            FailureCause::OffRoad => &mut self.interventions_off_road,
            FailureCause::Stuck => &mut self.interventions_stuck,
            FailureCause::Deviation => &mut self.interventions_deviation,
        }
    }

    /// Contact starts with props (static objects) counted so far.
    pub fn static_collisions_so_far(&self) -> u64 {
        self.collisions_building
            + self.collisions_wall
            + self.collisions_pole
            + self.collisions_tree
    }

    /// Safety-driver interventions of any cause counted so far (`interventions` once
    /// finished).
    pub fn interventions_so_far(&self) -> u64 {
        self.interventions_collision
            + self.interventions_off_road
            + self.interventions_stuck
            + self.interventions_deviation
    }

    /// Contact starts with vehicles counted so far (`collisions_vehicle` once finished).
    pub fn vehicle_collisions_so_far(&self) -> u64 {
        self.collisions_vehicle_ego_into + self.collisions_vehicle_into_ego
    }

    /// The measured (not derived) quantities a file gives: lengths and distance finite
    /// and at least 0, offsets and times finite.
    fn check_measured(&self) -> Result<(), String> {
        let lengths = [
            ("route_length_m", self.route_length_m),
            ("progress_m", self.progress_m),
            ("progress_unassisted_m", self.progress_unassisted_m),
            ("distance_km", self.distance_km),
        ];
        let optional = [
            ("dy_m", self.dy_m),
            ("dpsi_deg", self.dpsi_deg),
            ("time_to_recover_s", self.time_to_recover_s),
        ];
        for (column, v) in lengths {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "episode {}: column `{column}` is {v}; expected a finite number >= 0",
                    self.index
                ));
            }
        }
        for (column, v) in optional {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(format!(
                    "episode {}: column `{column}` is {v}; expected a finite number",
                    self.index
                ));
            }
        }
        if let Some(v) = self.off_road_m.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(format!(
                "episode {}: column `off_road_m` is {v}; expected a finite number >= 0",
                self.index
            ));
        }
        self.check_consistent()
    }

    /// The raw counts agree with each other: a part never exceeds its whole, and an
    /// intervention was recorded exactly when one was counted.
    fn check_consistent(&self) -> Result<(), String> {
        let static_collisions = self.static_collisions_so_far();
        let vehicle_collisions = self.vehicle_collisions_so_far();
        let interventions = self.interventions_so_far();
        let parts = [
            (
                "collisions_unassisted",
                self.collisions_unassisted as f64,
                "the prop collisions (building + wall + pole + tree)",
                static_collisions as f64,
            ),
            (
                "collisions_vehicle_unassisted",
                self.collisions_vehicle_unassisted as f64,
                "the vehicle collisions (ego_into + into_ego)",
                vehicle_collisions as f64,
            ),
            (
                "progress_unassisted_m",
                self.progress_unassisted_m,
                "progress_m",
                self.progress_m + 1e-6,
            ),
            (
                "off_road_m",
                self.off_road_m.unwrap_or(0.0),
                "the distance driven (distance_km x 1000)",
                self.distance_km * 1000.0 + 1e-3,
            ),
        ];
        for (column, part, whole_name, whole) in parts {
            if part > whole {
                return Err(format!(
                    "episode {}: column `{column}` is {part}, more than {whole_name}",
                    self.index
                ));
            }
        }
        if self.first_intervention.is_some() != (interventions > 0) {
            return Err(format!(
                "episode {}: column `first_intervention` is {}, but the interventions_* columns count {interventions}",
                self.index,
                self.first_intervention
                    .map_or("empty".to_string(), |c| format!("{c:?}"))
            ));
        }
        Ok(())
    }

    /// Compute the derived columns from the raw ones.
    pub fn finish(&mut self) {
        self.duration_s = self.steps as f64 * crate::world::sim::STEP_S;
        let completion = |progress_m: f64| {
            if self.route_length_m > 0.0 {
                (progress_m / self.route_length_m).clamp(0.0, 1.0)
            } else {
                1.0
            }
        };
        self.route_completion = completion(self.progress_unassisted_m);
        self.route_completion_assisted = completion(self.progress_m);
        let static_collisions = self.static_collisions_so_far();
        self.collisions_vehicle = self.vehicle_collisions_so_far();
        self.collisions = static_collisions + self.collisions_vehicle;
        self.interventions = self.interventions_so_far();
        let km = self.distance_km;
        self.collisions_per_km = metrics::per_km(self.collisions, km);
        self.collisions_vehicle_per_km = metrics::per_km(self.collisions_vehicle, km);
        self.off_road_events_per_km = metrics::per_km(self.off_road_events, km);
        self.interventions_per_km = metrics::per_km(self.interventions, km);
        self.autonomy = metrics::autonomy(self.interventions, self.duration_s);
        self.driving_score = metrics::driving_score(
            self.route_completion,
            self.collisions_unassisted,
            self.collisions_vehicle_unassisted,
        );
        self.driving_score_assisted = metrics::driving_score(
            self.route_completion_assisted,
            static_collisions,
            self.collisions_vehicle,
        );
    }

    /// Whether the policy, not the driving, ended the episode.
    pub fn policy_failed(&self) -> bool {
        self.outcome == Outcome::PolicyFailure
    }
}

/// Why episode rows cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{source_name}: {message}")]
pub struct RecordError {
    /// The file (and line) at fault.
    pub source_name: String,
    /// What was wrong.
    pub message: String,
}

/// CSV text of `rows` through the `csv` crate, the header (the row type's field names)
/// first. With no rows it is the header alone, named by serialising `template`, a value of
/// the row type: the csv crate writes a header only with a first row.
pub fn csv_text<T: Serialize>(rows: impl IntoIterator<Item = T>, template: T) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut any = false;
    for row in rows {
        w.serialize(row).expect("a row serialises to memory");
        any = true;
    }
    if !any {
        w.serialize(template).expect("a row serialises to memory");
    }
    let text = String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8");
    if any {
        text
    } else {
        format!("{}\n", text.lines().next().unwrap_or_default())
    }
}

/// The header line (without its line break) of the row type `template` belongs to.
pub fn csv_header<T: Serialize>(template: T) -> String {
    csv_text(std::iter::empty(), template)
        .trim_end()
        .to_string()
}

/// The `episodes.csv` header line, as the record's fields declare it.
pub fn episode_header() -> String {
    csv_header(EpisodeRecord::default())
}

/// `episodes.csv` text: the header and one row per record, sorted by episode index.
pub fn episodes_csv(records: &[EpisodeRecord]) -> String {
    let mut sorted: Vec<&EpisodeRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.index);
    csv_text(sorted, &EpisodeRecord::default())
}

/// Records from `episodes.csv`-shaped text (the header must match); `source` names the
/// text in errors, with the line at fault.
pub fn parse_episodes_csv(text: &str, source: &str) -> Result<Vec<EpisodeRecord>, RecordError> {
    let err = |message: String| RecordError {
        source_name: source.to_string(),
        message,
    };
    let header = text.lines().next().unwrap_or_default();
    if !earlier_headers().iter().any(|h| h == header) {
        return Err(err(
            "not an episodes file of this roadtest version (header differs)".into(),
        ));
    }
    let mut reader = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let mut out = Vec::new();
    for row in reader.deserialize::<EpisodeRecord>() {
        let at = |e: &csv::Error| match e.position() {
            Some(p) => format!("{source} line {}", p.line()),
            None => source.to_string(),
        };
        let mut r = row.map_err(|e| RecordError {
            source_name: at(&e),
            message: csv_error_text(&e),
        })?;
        // The rates are recomputed from these: a negative or infinite distance would
        // make any count of collisions a passing rate.
        r.check_measured().map_err(err)?;
        r.finish();
        out.push(r);
    }
    Ok(out)
}

/// The episodes headers roadtest has written, newest first: files from before
/// `off_road_m` read it as empty, files from before traffic also read the
/// `collisions_vehicle*` columns as 0.
fn earlier_headers() -> [String; 3] {
    let without = |drop: &dyn Fn(&str) -> bool| {
        episode_header()
            .split(',')
            .filter(|c| !drop(c))
            .collect::<Vec<_>>()
            .join(",")
    };
    [
        episode_header(),
        without(&|c| c == "off_road_m"),
        without(&|c| c == "off_road_m" || c.starts_with("collisions_vehicle")),
    ]
}

/// The csv crate's message without its own position prefix (we name the line).
pub(crate) fn csv_error_text(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(f) => format!("field {}: {}", f + 1, err.kind()),
            None => err.kind().to_string(),
        },
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields, expected {expected_len}"),
        _ => e.to_string(),
    }
}
