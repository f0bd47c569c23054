//! The rules that end an episode or call the safety driver, as one unit: a step's
//! measurements in, a [`Verdict`] out (MetaDrive's `done_function`, CARLA's typed
//! traffic events). The runner only acts on what the judge says.
//!
//! Route protocols: the route is done -> completed; otherwise a collision (with a prop
//! or another vehicle), off the driving lanes longer than `failure.off_road_s`, slower
//! than [`STUCK_MPS`] longer than `failure.stuck_s` (not counting time held up by
//! traffic), or farther than `failure.deviation_m` from the route is a failure,
//! which ends the episode or calls the safety driver (`on_failure`).
//!
//! Recovery (the paper's protocol): within `window_s` of the start and without a
//! collision, the vehicle reaches |e_y| < `e_y_tol_m` and |e_psi| < `e_psi_tol_deg`
//! relative to the route's lane and holds both for `hold_s`; time-to-recover is when that
//! held stretch began. Errors are measured against the lane the car was offset from.

use super::outcome::{FailureCause, Outcome};
use super::protocol::{Design, FailureSection, OnFailure, Protocol, RecoverySection};
use crate::episode::monitor::MonitorStep;
use crate::world::sim::STEP_S;

pub use crate::episode::monitor::STUCK_MPS;

/// What the judge decided after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Drive on.
    Continue,
    /// The safety driver puts the car back on the route; the episode goes on.
    Intervene(FailureCause),
    /// The episode is over.
    End(Outcome),
}

/// One episode's judge: the protocol's rules and the runs of steps they count.
#[derive(Debug, Clone)]
pub struct Judge {
    rules: Rules,
    runs: Runs,
}

/// The runs of steps the rules count.
#[derive(Debug, Clone, Default)]
struct Runs {
    off_road_steps: usize,
    stuck_steps: usize,
    hold_steps: usize,
    hold_start_s: f64,
    time_to_recover_s: Option<f64>,
}

#[derive(Debug, Clone)]
enum Rules {
    Routes {
        failure: FailureSection,
        on_failure: OnFailure,
    },
    /// Free drive: the route rules without completion and without deviation.
    FreeDrive {
        failure: FailureSection,
        on_failure: OnFailure,
    },
    Recovery(RecoverySection),
}

impl Judge {
    /// A judge for one episode of `protocol`.
    pub fn new(protocol: &Protocol) -> Self {
        let rules = match &protocol.design {
            Design::Routes => Rules::Routes {
                failure: protocol.failure.clone(),
                on_failure: protocol.protocol.on_failure,
            },
            Design::Recovery(r) => Rules::Recovery(r.clone()),
            Design::FreeDrive => Rules::FreeDrive {
                failure: FailureSection {
                    deviation_m: f64::INFINITY,
                    ..protocol.failure.clone()
                },
                on_failure: protocol.protocol.on_failure,
            },
        };
        Self {
            rules,
            runs: Runs::default(),
        }
    }

    /// A recovery trial's judge from its rules alone (the recovery-route captures of
    /// `roadtest collect --recovery` keep only what the protocol would call recovered).
    pub fn recovery(section: &RecoverySection) -> Self {
        Self {
            rules: Rules::Recovery(section.clone()),
            runs: Runs::default(),
        }
    }

    /// Judge step `t` (0-based) from what the monitor measured and whether the route's
    /// end has been reached.
    pub fn judge(&mut self, t: usize, step: &MonitorStep, route_done: bool) -> Verdict {
        let runs = &mut self.runs;
        match &self.rules {
            Rules::Recovery(r) => runs.recovery(r, t, step),
            Rules::Routes { .. } if route_done => Verdict::End(Outcome::Completed),
            Rules::Routes {
                failure,
                on_failure,
            }
            | Rules::FreeDrive {
                failure,
                on_failure,
            } => match runs.failure(failure, step) {
                None => Verdict::Continue,
                Some(cause) => match on_failure {
                    OnFailure::Terminate => Verdict::End(Outcome::Failed(cause)),
                    OnFailure::Intervene => {
                        runs.off_road_steps = 0;
                        runs.stuck_steps = 0;
                        Verdict::Intervene(cause)
                    }
                },
            },
        }
    }

    /// How an episode ends when its time runs out.
    pub fn at_time_limit(&self) -> Outcome {
        match self.rules {
            Rules::Routes { .. } => Outcome::Timeout,
            // A free drive is done when it has driven its time.
            Rules::FreeDrive { .. } => Outcome::Completed,
            Rules::Recovery(_) => Outcome::NotRecovered,
        }
    }

    /// Whether this is a free drive (no route: progress is the odometer's).
    pub fn is_free_drive(&self) -> bool {
        matches!(self.rules, Rules::FreeDrive { .. })
    }

    /// Whether this is a recovery trial.
    pub fn is_recovery(&self) -> bool {
        matches!(self.rules, Rules::Recovery(_))
    }

    /// When the held stretch of a successful recovery began, seconds from the start.
    pub fn time_to_recover_s(&self) -> Option<f64> {
        self.runs.time_to_recover_s
    }
}

impl Runs {
    fn failure(&mut self, f: &FailureSection, step: &MonitorStep) -> Option<FailureCause> {
        let per_s = 1.0 / STEP_S;
        self.off_road_steps = if step.on_driving_lane {
            0
        } else {
            self.off_road_steps + 1
        };
        // Waiting behind a stopped car or for a reserved junction is not being stuck.
        self.stuck_steps = if step.speed_mps < STUCK_MPS && !step.held_up_by_traffic {
            self.stuck_steps + 1
        } else {
            0
        };
        if !step.collisions.is_empty() || !step.vehicle_collisions.is_empty() {
            Some(FailureCause::Collision)
        } else if self.off_road_steps as f64 > f.off_road_s * per_s {
            Some(FailureCause::OffRoad)
        } else if self.stuck_steps as f64 > f.stuck_s * per_s {
            Some(FailureCause::Stuck)
        } else if step.route_e_y_m.abs() > f.deviation_m {
            Some(FailureCause::Deviation)
        } else {
            None
        }
    }

    fn recovery(&mut self, r: &RecoverySection, t: usize, step: &MonitorStep) -> Verdict {
        if !step.collisions.is_empty() || !step.vehicle_collisions.is_empty() {
            return Verdict::End(Outcome::Failed(FailureCause::Collision));
        }
        let elapsed_s = (t + 1) as f64 * STEP_S;
        let on_lane = step.route_e_y_m.abs() < r.e_y_tol_m
            && step.route_e_psi_rad.abs() < r.e_psi_tol_deg.to_radians();
        if !on_lane {
            self.hold_steps = 0;
            return if elapsed_s > r.window_s + 1e-9 {
                Verdict::End(Outcome::NotRecovered)
            } else {
                Verdict::Continue
            };
        }
        if self.hold_steps == 0 {
            self.hold_start_s = t as f64 * STEP_S;
            if self.hold_start_s > r.window_s + 1e-9 {
                return Verdict::End(Outcome::NotRecovered);
            }
        }
        self.hold_steps += 1;
        if self.hold_steps as f64 >= r.hold_s / STEP_S - 1e-9 {
            self.time_to_recover_s = Some(self.hold_start_s);
            return Verdict::End(Outcome::Recovered);
        }
        Verdict::Continue
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn protocol(kind: &str, on_failure: &str) -> Protocol {
        let recovery = if kind == "recovery" {
            "[recovery]\ndy_m = [1.0]\ndpsi_deg = [0.0]\nwindow_s = 1.0\nhold_s = 0.5\ne_y_tol_m = 0.5\ne_psi_tol_deg = 5.0\n"
        } else {
            ""
        };
        let length_m = if kind == "free-drive" { 150.0 } else { 100.0 };
        let text = format!(
            "[protocol]\nname = \"p\"\nkind = \"{kind}\"\ntowns = [\"t\"]\nseeds = [0]\nepisode_s = 10.0\ninitial_speed_mps = 0.0\non_failure = \"{on_failure}\"\n[routes]\nper_town = 1\nlength_m = {length_m}\n[failure]\noff_road_s = 0.1\nstuck_s = 0.2\n{recovery}"
        );
        Protocol::from_toml("p.toml", &text).unwrap()
    }

    fn step(e_y_m: f64, on_lane: bool, speed_mps: f64) -> MonitorStep {
        MonitorStep {
            progress_m: 0.0,
            route_e_y_m: e_y_m,
            route_e_psi_rad: 0.0,
            on_driving_lane: on_lane,
            left_road: false,
            collisions: Vec::new(),
            speed_mps,
            vehicle_collisions: Vec::new(),
            held_up_by_traffic: false,
        }
    }

    #[test]
    fn a_vehicle_collision_fails_and_waiting_behind_a_stopped_car_is_not_stuck() {
        use crate::world::sim::{Striker, VehicleCollision};
        let mut j = Judge::new(&protocol("routes", "terminate"));
        let waiting = MonitorStep {
            held_up_by_traffic: true,
            ..step(0.0, true, 0.0)
        };
        // stuck_s is 0.2 s = 4 steps: far more than that behind a stopped car is fine.
        for t in 0..400 {
            assert_eq!(j.judge(t, &waiting, false), Verdict::Continue, "step {t}");
        }
        let hit = MonitorStep {
            vehicle_collisions: vec![VehicleCollision {
                car: 3,
                striker: Striker::Car,
            }],
            ..step(0.0, true, 5.0)
        };
        assert_eq!(
            j.judge(400, &hit, false),
            Verdict::End(Outcome::Failed(FailureCause::Collision))
        );
        // Standing still with nothing ahead is stuck after 0.2 s.
        let mut j = Judge::new(&protocol("routes", "terminate"));
        let stuck =
            (0..400).find(|&t| j.judge(t, &step(0.0, true, 0.0), false) != Verdict::Continue);
        assert_eq!(stuck, Some(4));
    }

    #[test]
    fn route_rules_count_runs_and_name_the_cause() {
        let mut j = Judge::new(&protocol("routes", "intervene"));
        // Off the lanes: 0.1 s is 2 steps, so the third step off the road is a failure.
        let off = step(0.0, false, 5.0);
        assert_eq!(j.judge(0, &off, false), Verdict::Continue);
        assert_eq!(j.judge(1, &off, false), Verdict::Continue);
        assert_eq!(
            j.judge(2, &off, false),
            Verdict::Intervene(FailureCause::OffRoad)
        );
        // The intervention restarted the count.
        assert_eq!(j.judge(3, &off, false), Verdict::Continue);
        // Slow for more than 0.2 s (4 steps) is stuck.
        let slow = step(0.0, true, 0.1);
        let verdicts: Vec<Verdict> = (0..5).map(|t| j.judge(t, &slow, false)).collect();
        assert_eq!(verdicts[4], Verdict::Intervene(FailureCause::Stuck));
        assert_eq!(
            j.judge(9, &step(31.0, true, 5.0), false),
            Verdict::Intervene(FailureCause::Deviation)
        );
        let mut hit = step(0.0, true, 5.0);
        hit.collisions
            .push((0, crate::world::scene::PropKind::Pole));
        assert_eq!(
            j.judge(10, &hit, false),
            Verdict::Intervene(FailureCause::Collision)
        );
        assert_eq!(
            j.judge(11, &hit, true),
            Verdict::End(Outcome::Completed),
            "a finished route beats everything"
        );
        assert_eq!(j.at_time_limit(), Outcome::Timeout);
        let mut t = Judge::new(&protocol("routes", "terminate"));
        assert_eq!(
            t.judge(0, &hit, false),
            Verdict::End(Outcome::Failed(FailureCause::Collision))
        );
    }

    #[test]
    fn free_drive_never_deviates_and_never_completes() {
        let mut j = Judge::new(&protocol("free-drive", "intervene"));
        // A kilometre from the route the expert follows, at the route's end: carry on.
        assert_eq!(
            j.judge(0, &step(1000.0, true, 5.0), true),
            Verdict::Continue
        );
        let slow = step(1000.0, true, 0.1);
        let verdicts: Vec<Verdict> = (1..6).map(|t| j.judge(t, &slow, true)).collect();
        assert_eq!(verdicts[4], Verdict::Intervene(FailureCause::Stuck));
        assert_eq!(j.at_time_limit(), Outcome::Completed, "it drove its time");
        assert!(j.is_free_drive() && !j.is_recovery());
    }

    #[test]
    fn recovery_needs_the_lane_within_the_window_held_long_enough() {
        // hold 0.5 s = 10 steps; window 1 s.
        let mut j = Judge::new(&protocol("recovery", "terminate"));
        let (far, near) = (step(2.0, true, 8.0), step(0.1, true, 8.0));
        for t in 0..5 {
            assert_eq!(j.judge(t, &far, false), Verdict::Continue);
        }
        for t in 5..14 {
            assert_eq!(j.judge(t, &near, false), Verdict::Continue, "step {t}");
        }
        assert_eq!(j.judge(14, &near, false), Verdict::End(Outcome::Recovered));
        assert_eq!(j.time_to_recover_s(), Some(0.25));
        // Never near: not recovered once the window is over.
        let mut late = Judge::new(&protocol("recovery", "terminate"));
        let v: Vec<Verdict> = (0..21).map(|t| late.judge(t, &far, false)).collect();
        assert_eq!(v[19], Verdict::Continue);
        assert_eq!(v[20], Verdict::End(Outcome::NotRecovered));
        assert_eq!(late.at_time_limit(), Outcome::NotRecovered);
    }
}
