//! Protocol files (`scenarios/protocols/*.toml`): which towns, routes, seeds and
//! conditions an evaluation runs, what a seed perturbs, and how failures are handled.
//! Unknown keys and bad values are errors naming the file and the key. The episode list
//! a protocol expands to is deterministic and numbered; shards are slices of it.

use super::limits::Limits;
use super::select::SelectSection;
use serde::Deserialize;

use crate::world::traffic::{TrafficConfig, TrafficVehicle};

use crate::config::{self, ConfigError};

/// The protocol file's `kind` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Drive fixed routes; completion, infractions, interventions.
    Routes,
    /// Start at controlled offsets from the lane; recovery rate and time.
    Recovery,
    /// Drive from spawn points with no route for `episode_s`; distance per intervention.
    FreeDrive,
}

impl Kind {
    /// As the protocol file (and a leaderboard row) writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Routes => "routes",
            Self::Recovery => "recovery",
            Self::FreeDrive => "free-drive",
        }
    }
}

/// What happens at a failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnFailure {
    /// A simulated safety driver puts the car back on the route and counts an intervention.
    Intervene,
    /// The episode ends at the first failure.
    Terminate,
}

/// The `[protocol]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolSection {
    /// The protocol's name (run directories, leaderboard).
    pub name: String,
    /// A sentence about it.
    #[serde(default)]
    pub description: String,
    /// Routes or recovery.
    pub kind: Kind,
    /// Built-in town names or OpenDRIVE paths; empty with `towns_from_maps_dir`.
    #[serde(default)]
    pub towns: Vec<String>,
    /// Take the towns from `--maps-dir` (every `*.xodr` there).
    #[serde(default)]
    pub towns_from_maps_dir: bool,
    /// Protocol seeds: each episode runs once per seed.
    pub seeds: Vec<u64>,
    /// Episode length, seconds.
    pub episode_s: f64,
    /// Speed the car starts at, m/s.
    pub initial_speed_mps: f64,
    /// What a failure does.
    pub on_failure: OnFailure,
}

/// The `[routes]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoutesSection {
    /// Routes per town, from `routes::route_set` (spread spawn points, rotating turns).
    pub per_town: usize,
    /// Route length, metres.
    pub length_m: f64,
}

/// The `[perturb]` table: what a seed varies.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PerturbSection {
    /// The paper's start jitter (heading +-3 deg, lateral +-0.25 m, longitudinal +-0.5 m).
    #[serde(default)]
    pub start_jitter: bool,
    /// LiDAR range noise, metres (standard deviation).
    #[serde(default)]
    pub lidar_noise_std_m: f64,
    /// Lighting drawn from the seed.
    #[serde(default)]
    pub lighting: bool,
    /// Draw the debug waypoints into the RGB image (the paper's privileged condition).
    #[serde(default)]
    pub debug_waypoints: bool,
    /// Gaussian noise on each waypoint of `waypoints` and `route`, metres (standard
    /// deviation on x and on y; `episode::route_context`).
    #[serde(default)]
    pub route_noise_m: f64,
    /// The route context (`waypoints`, `route`, `command`) lags the other inputs by this
    /// many frames (50 ms each).
    #[serde(default)]
    pub route_lag_frames: usize,
    /// Inputs the policy receives as zeros: any of "waypoints", "route", "command".
    #[serde(default)]
    pub withhold: Vec<String>,
}

/// What `[perturb] withhold` may name.
pub const WITHHOLDABLE: [&str; 3] = ["waypoints", "route", "command"];

impl PerturbSection {
    /// The route-context perturbation an environment applies.
    pub fn route_context(&self) -> crate::episode::route_context::RouteContextPerturb {
        let held = |name: &str| self.withhold.iter().any(|w| w == name);
        crate::episode::route_context::RouteContextPerturb {
            noise_std_m: self.route_noise_m,
            lag_frames: self.route_lag_frames,
            withhold_waypoints: held("waypoints"),
            withhold_route: held("route"),
            withhold_command: held("command"),
        }
    }
}

/// The `[failure]` table: what counts as a failure.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureSection {
    /// Off the driving lanes this long is a failure (s).
    #[serde(default = "off_road_s")]
    pub off_road_s: f64,
    /// Slower than 0.5 m/s this long, route unfinished, is a failure (s).
    #[serde(default = "stuck_s")]
    pub stuck_s: f64,
    /// Farther than this from the route is a failure (m).
    #[serde(default = "deviation_m")]
    pub deviation_m: f64,
}

fn off_road_s() -> f64 {
    2.0
}
fn stuck_s() -> f64 {
    10.0
}
fn deviation_m() -> f64 {
    30.0
}

impl Default for FailureSection {
    fn default() -> Self {
        Self {
            off_road_s: off_road_s(),
            stuck_s: stuck_s(),
            deviation_m: deviation_m(),
        }
    }
}

/// The `[recovery]` table: the offset grid and the success rule.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecoverySection {
    /// Lateral offsets, m, positive to the RIGHT of the lane (the paper's CARLA frame).
    pub dy_m: Vec<f64>,
    /// Heading offsets, deg, positive to the RIGHT (clockwise, CARLA's yaw).
    pub dpsi_deg: Vec<f64>,
    /// Time allowed to reach the lane, seconds.
    pub window_s: f64,
    /// Time the lane must be held, seconds.
    pub hold_s: f64,
    /// Lateral tolerance, metres.
    pub e_y_tol_m: f64,
    /// Heading tolerance, degrees.
    pub e_psi_tol_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProtocolFile {
    protocol: ProtocolSection,
    routes: RoutesSection,
    #[serde(default)]
    perturb: PerturbSection,
    #[serde(default)]
    failure: FailureSection,
    recovery: Option<RecoverySection>,
    traffic: Option<TrafficSection>,
    #[serde(default)]
    limits: Limits,
    select: Option<SelectSection>,
}

/// The `[traffic]` table: other vehicles on the roads (none without it).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrafficSection {
    /// Cars per km of driving lane (each town gets round(density x its driving lanes'
    /// length); NoCrash's "regular" and "dense" are the presets' 4 and 12).
    pub density_per_km: f64,
    /// Cars brake for the ego and yield junctions it holds (nuPlan's CLS-R); false:
    /// they ignore it (CLS-NR).
    pub reactive: bool,
    /// The cars' IDM parameters and body (default: [`TrafficVehicle::default`]).
    #[serde(default)]
    pub vehicle: TrafficVehicle,
}

/// The most cars per km of driving lane a protocol may ask for (a standstill queue
/// holds about 150).
pub const MAX_DENSITY_PER_KM: f64 = 60.0;

impl TrafficSection {
    /// The cars of a town whose driving lanes are `driving_length_m` long.
    pub fn config(&self, driving_length_m: f64) -> TrafficConfig {
        TrafficConfig {
            count: (self.density_per_km * driving_length_m / 1000.0).round() as usize,
            reactive: self.reactive,
            vehicle: self.vehicle.clone(),
        }
    }
}

/// A validated protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    /// The `[protocol]` table.
    pub protocol: ProtocolSection,
    /// The `[routes]` table.
    pub routes: RoutesSection,
    /// The `[perturb]` table.
    pub perturb: PerturbSection,
    /// The `[failure]` table.
    pub failure: FailureSection,
    /// The kind, with its own table.
    pub design: Design,
    /// The `[traffic]` table, if the protocol has other vehicles.
    pub traffic: Option<TrafficSection>,
    /// The `[limits]` table: how long a policy may take (defaults when absent).
    pub limits: Limits,
    /// The `[select]` table: only these episodes of the design (all without it).
    pub select: Option<SelectSection>,
}

/// The speed a free drive's path length is sized for, m/s (the vehicle's top speed is
/// below it).
pub const FREE_DRIVE_MAX_SPEED_MPS: f64 = 15.0;

/// What a protocol's episodes are: the kind with the table that only that kind has.
#[derive(Debug, Clone, PartialEq)]
pub enum Design {
    /// Drive each route from its start.
    Routes,
    /// Start at each controlled offset of the grid and judge the recovery.
    Recovery(RecoverySection),
    /// Drive from spawn points for `episode_s` with no route to follow: only collisions,
    /// off-road and stuck are failures (never a deviation); distance is the odometer's.
    FreeDrive,
}

/// One episode of a protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSpec {
    /// Position in the protocol's episode list (stable; shards slice by it).
    pub index: usize,
    /// The town.
    pub town: String,
    /// Route index in the town's route set.
    pub route: usize,
    /// The protocol seed.
    pub seed: u64,
    /// (dy right m, dpsi right deg) for recovery episodes.
    pub offset: Option<(f64, f64)>,
}

impl EpisodeSpec {
    /// The condition an episode belongs to in the summary.
    pub fn condition(&self) -> String {
        match self.offset {
            Some((dy, dpsi)) => format!("dy={dy:+.1}m dpsi={dpsi:+.0}deg"),
            None => self.town.clone(),
        }
    }
}

/// The `[protocol]` and `[routes]` keys: a name, towns, distinct seeds, an episode
/// length, a start speed, and a route set of sensible size.
fn check_episodes(
    file: &ProtocolFile,
    bad: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let p = &file.protocol;
    if p.name.trim().is_empty() {
        return Err(bad("protocol.name", "must not be empty".into()));
    }
    if p.towns.is_empty() && !p.towns_from_maps_dir {
        return Err(bad(
            "protocol.towns",
            "names no town (or set towns_from_maps_dir = true)".into(),
        ));
    }
    if p.seeds.is_empty() {
        return Err(bad("protocol.seeds", "needs at least one seed".into()));
    }
    let mut seeds = p.seeds.clone();
    seeds.sort();
    seeds.dedup();
    if seeds.len() != p.seeds.len() {
        return Err(bad("protocol.seeds", "lists a seed twice".into()));
    }
    if !(p.episode_s > 0.0 && p.episode_s <= 3600.0) {
        return Err(bad(
            "protocol.episode_s",
            format!("{} is not in (0, 3600] seconds", p.episode_s),
        ));
    }
    if !(p.initial_speed_mps >= 0.0 && p.initial_speed_mps <= 30.0) {
        return Err(bad(
            "protocol.initial_speed_mps",
            format!("{} is not in [0, 30] m/s", p.initial_speed_mps),
        ));
    }
    if file.routes.per_town == 0 || file.routes.per_town > 1000 {
        return Err(bad(
            "routes.per_town",
            format!("{} is not in 1..=1000", file.routes.per_town),
        ));
    }
    if !(file.routes.length_m >= 10.0 && file.routes.length_m <= 20_000.0) {
        return Err(bad(
            "routes.length_m",
            format!("{} is not in [10, 20000] m", file.routes.length_m),
        ));
    }
    Ok(())
}

/// The episode design the protocol's kind and `[recovery]` table make.
fn design_of(
    file: &ProtocolFile,
    bad: &dyn Fn(&str, String) -> ConfigError,
) -> Result<Design, ConfigError> {
    let p = &file.protocol;
    Ok(match (p.kind, file.recovery.clone()) {
        (Kind::Recovery, None) => {
            return Err(bad(
                "recovery",
                "a recovery protocol needs a [recovery] table".into(),
            ));
        }
        (Kind::Routes | Kind::FreeDrive, Some(_)) => {
            return Err(bad(
                "recovery",
                "only a protocol of kind \"recovery\" takes a [recovery] table".into(),
            ));
        }
        (Kind::FreeDrive, None) => {
            // The expert follows a first-successor path of routes.length_m; it must
            // outlast the episode at the fastest a car drives here.
            let need_m = p.episode_s * FREE_DRIVE_MAX_SPEED_MPS;
            if file.routes.length_m < need_m {
                return Err(bad(
                    "routes.length_m",
                    format!(
                        "{} m is shorter than episode_s x {FREE_DRIVE_MAX_SPEED_MPS} m/s = {need_m} m (the path a free drive's expert follows must outlast the episode)",
                        file.routes.length_m
                    ),
                ));
            }
            Design::FreeDrive
        }
        (Kind::Recovery, Some(mut r)) => {
            validate_recovery(&r, p.episode_s, bad)?;
            // -0.0 is 0.0: one offset, one condition, in every output.
            for v in r.dy_m.iter_mut().chain(r.dpsi_deg.iter_mut()) {
                *v += 0.0;
            }
            Design::Recovery(r)
        }
        (Kind::Routes, None) => Design::Routes,
    })
}

impl Protocol {
    /// Parse and validate a protocol's TOML text; `path` names it in errors.
    pub fn from_toml(path: &str, text: &str) -> Result<Self, ConfigError> {
        let file: ProtocolFile = config::parse(path, text)?;
        let bad = |key: &str, message: String| ConfigError::value(path, key, message);
        check_episodes(&file, &bad)?;
        validate_perturb(&file.perturb).map_err(|(key, m)| bad(key, m))?;
        let f = &file.failure;
        for (key, v) in [
            ("failure.off_road_s", f.off_road_s),
            ("failure.stuck_s", f.stuck_s),
            ("failure.deviation_m", f.deviation_m),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(bad(key, format!("{v} must be positive")));
            }
        }
        let design = design_of(&file, &bad)?;
        if let Some(t) = &file.traffic {
            let d = t.density_per_km;
            if !(d.is_finite() && (0.0..=MAX_DENSITY_PER_KM).contains(&d)) {
                return Err(bad(
                    "traffic.density_per_km",
                    format!("{d} is not in [0, {MAX_DENSITY_PER_KM}] cars per km of driving lane"),
                ));
            }
            if let Some(why) = t.vehicle.invalid() {
                let key = format!("traffic.vehicle.{}", why.split(' ').next().unwrap_or(""));
                return Err(bad(&key, why));
            }
        }
        if let Some((key, why)) = file.limits.invalid() {
            return Err(bad(key, why));
        }
        let select = file.select;
        let mut protocol = Self {
            protocol: file.protocol,
            routes: file.routes,
            perturb: file.perturb,
            failure: file.failure,
            design,
            traffic: file.traffic,
            limits: file.limits,
            select: None,
        };
        if let Some(select) = select {
            if protocol.protocol.towns_from_maps_dir {
                return Err(bad(
                    "select",
                    "needs the protocol's own towns list (with towns_from_maps_dir the design's size is the folder's)".into(),
                ));
            }
            // The design's size as `episodes` counts it: one definition of the nesting.
            let full = protocol.episodes(&protocol.protocol.towns).len();
            if let Some(why) = select.invalid(full) {
                return Err(bad("select.episodes", why));
            }
            protocol.select = Some(select);
        }
        Ok(protocol)
    }

    /// The recovery grid and its success rule, for a recovery protocol.
    pub fn recovery(&self) -> Option<&RecoverySection> {
        match &self.design {
            Design::Recovery(r) => Some(r),
            Design::Routes | Design::FreeDrive => None,
        }
    }

    /// Whether episodes drive without a route to follow (free drive).
    pub fn is_free_drive(&self) -> bool {
        self.design == Design::FreeDrive
    }

    /// Every episode over `towns` (the resolved town names, in order): town, route,
    /// recovery condition, seed — nested in that order; with `[select]`, the ones it
    /// names, numbered from 0.
    pub fn episodes(&self, towns: &[String]) -> Vec<EpisodeSpec> {
        let offsets: Vec<Option<(f64, f64)>> = match self.recovery() {
            Some(r) => r
                .dy_m
                .iter()
                .flat_map(|&dy| r.dpsi_deg.iter().map(move |&dpsi| Some((dy, dpsi))))
                .collect(),
            None => vec![None],
        };
        let mut out = Vec::new();
        for town in towns {
            for route in 0..self.routes.per_town {
                for offset in &offsets {
                    for &seed in &self.protocol.seeds {
                        out.push(EpisodeSpec {
                            index: out.len(),
                            town: town.clone(),
                            route,
                            seed,
                            offset: *offset,
                        });
                    }
                }
            }
        }
        match &self.select {
            Some(select) => select.apply(out),
            None => out,
        }
    }

    /// Simulation steps in an episode.
    pub fn steps(&self) -> usize {
        (self.protocol.episode_s / crate::world::sim::STEP_S).round() as usize
    }
}

/// The `[perturb]` table: LiDAR and route noise and the lag in range, `withhold`
/// naming inputs that carry route context, each once.
fn validate_perturb(p: &PerturbSection) -> Result<(), (&'static str, String)> {
    use crate::episode::route_context::{MAX_LAG_FRAMES, MAX_NOISE_M};
    let n = p.lidar_noise_std_m;
    if !(0.0..=1.0).contains(&n) {
        return Err((
            "perturb.lidar_noise_std_m",
            format!("{n} is not in [0, 1] m"),
        ));
    }
    if !(0.0..=MAX_NOISE_M).contains(&p.route_noise_m) {
        return Err((
            "perturb.route_noise_m",
            format!("{} is not in [0, {MAX_NOISE_M}] m", p.route_noise_m),
        ));
    }
    if p.route_lag_frames > MAX_LAG_FRAMES {
        return Err((
            "perturb.route_lag_frames",
            format!(
                "{} is not in 0..={MAX_LAG_FRAMES} frames",
                p.route_lag_frames
            ),
        ));
    }
    for (i, w) in p.withhold.iter().enumerate() {
        if !WITHHOLDABLE.contains(&w.as_str()) {
            return Err((
                "perturb.withhold",
                format!("{w:?} is not one of {}", WITHHOLDABLE.join(", ")),
            ));
        }
        if p.withhold[..i].contains(w) {
            return Err(("perturb.withhold", format!("names {w:?} twice")));
        }
    }
    Ok(())
}

/// The `[recovery]` table's ranges, and a window that fits the episode.
fn validate_recovery(
    r: &RecoverySection,
    episode_s: f64,
    bad: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if r.dy_m.is_empty() || r.dy_m.iter().any(|v| v.is_nan() || v.abs() > 10.0) {
        return Err(bad("recovery.dy_m", "needs offsets within +-10 m".into()));
    }
    if r.dpsi_deg.is_empty() || r.dpsi_deg.iter().any(|v| v.is_nan() || v.abs() > 90.0) {
        return Err(bad(
            "recovery.dpsi_deg",
            "needs offsets within +-90 deg".into(),
        ));
    }
    // Conditions are named at 0.1 m and 1 deg (`dy=+1.0m dpsi=+5deg`): two offsets that
    // read the same there would be one condition in one output and two in another.
    for (key, values, per_unit, unit) in [
        ("recovery.dy_m", &r.dy_m, 10.0, "0.1 m"),
        ("recovery.dpsi_deg", &r.dpsi_deg, 1.0, "1 deg"),
    ] {
        for (i, v) in values.iter().enumerate() {
            let named = |x: f64| (x * per_unit).round() as i64;
            if let Some(w) = values[..i].iter().find(|&&w| named(w) == named(*v)) {
                return Err(bad(
                    key,
                    format!(
                        "{v} and {w} are one offset at the {unit} conditions are named at; give each offset once"
                    ),
                ));
            }
        }
    }
    for (key, v) in [
        ("recovery.window_s", r.window_s),
        ("recovery.hold_s", r.hold_s),
        ("recovery.e_y_tol_m", r.e_y_tol_m),
        ("recovery.e_psi_tol_deg", r.e_psi_tol_deg),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(bad(key, format!("{v} must be positive")));
        }
    }
    if r.window_s + r.hold_s > episode_s + 1e-9 {
        return Err(bad(
            "protocol.episode_s",
            format!(
                "{} s is shorter than recovery.window_s + hold_s = {} s",
                episode_s,
                r.window_s + r.hold_s
            ),
        ));
    }
    Ok(())
}
