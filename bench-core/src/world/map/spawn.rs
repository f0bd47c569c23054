//! Spawn points (CARLA-like, deterministic and indexed) and the paper's maneuver
//! enumeration: walk forward in 2 m steps (up to 40) to the first branching point; for
//! each branch compare the heading 16 m further along with the heading at the branch;
//! left if > 25 deg, right if < -25 deg, else straight.

use std::fmt;

use super::{LanePoint, RoadMap};
use crate::geom::{Pose2, wrap_angle_rad};

/// The paper's maneuver classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Maneuver {
    /// Heading change of more than +25 degrees.
    Left,
    /// Within +-25 degrees.
    Straight,
    /// Heading change of more than -25 degrees.
    Right,
}

impl Maneuver {
    /// The paper's 25-degree rule on a heading change (internal frame: + = left).
    pub fn classify(delta_heading_rad: f64) -> Self {
        let threshold = 25f64.to_radians();
        if delta_heading_rad > threshold {
            Self::Left
        } else if delta_heading_rad < -threshold {
            Self::Right
        } else {
            Self::Straight
        }
    }
}

impl Maneuver {
    /// The paper's check of what a rollout actually did: the signed extremum of
    /// wrap(psi_t - psi_0) over the yaw trajectory (internal frame, radians), classified
    /// with the same 25-degree rule. `None` for an empty trajectory.
    pub fn executed(yaw_rad: &[f64]) -> Option<Self> {
        let first = *yaw_rad.first()?;
        let extremum =
            yaw_rad
                .iter()
                .map(|&psi| wrap_angle_rad(psi - first))
                .fold(
                    0.0f64,
                    |best, d| if d.abs() > best.abs() { d } else { best },
                );
        Some(Self::classify(extremum))
    }
}

impl fmt::Display for Maneuver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Left => "Left",
            Self::Straight => "Straight",
            Self::Right => "Right",
        })
    }
}

impl std::str::FromStr for Maneuver {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "left" => Ok(Self::Left),
            "straight" => Ok(Self::Straight),
            "right" => Ok(Self::Right),
            other => Err(format!(
                "unknown maneuver {other:?}: expected left, straight or right"
            )),
        }
    }
}

/// A numbered place a vehicle may start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpawnPoint {
    /// Its number in the map's spawn list.
    pub index: usize,
    /// Where on its lane.
    pub at: LanePoint,
    /// Position and travel heading.
    pub pose: Pose2,
}

/// How spawn points are laid out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpawnRules {
    /// A point at every lane start, then one every `spacing_m` along the lane.
    pub spacing_m: f64,
    /// How far into a lane its first point sits.
    pub start_offset_m: f64,
    /// Drop a point closer than this to one already kept (thinning).
    pub min_separation_m: f64,
    /// Lanes shorter than this get no spawn point.
    pub min_lane_m: f64,
}

impl Default for SpawnRules {
    fn default() -> Self {
        Self {
            spacing_m: 20.0,
            start_offset_m: 2.0,
            min_separation_m: 8.0,
            min_lane_m: 6.0,
        }
    }
}

/// One branch at a fork, with its label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Branch {
    /// The branch's first lane point past the fork.
    pub first: LanePoint,
    /// The maneuver it is.
    pub maneuver: Maneuver,
    /// Heading change over the branch, radians (internal frame: + = left).
    pub delta_heading_rad: f64,
}

/// The first branching point ahead of a lane point and its labelled branches.
#[derive(Debug, Clone, PartialEq)]
pub struct Fork {
    /// The lane point where the lanes branch.
    pub at: LanePoint,
    /// Waypoint steps from the start to the fork.
    pub steps: usize,
    /// The branches, with their maneuvers.
    pub branches: Vec<Branch>,
}

impl Fork {
    /// The feasible maneuvers, sorted and deduplicated (e.g. Left+Straight).
    pub fn maneuvers(&self) -> Vec<Maneuver> {
        let mut m: Vec<Maneuver> = self.branches.iter().map(|b| b.maneuver).collect();
        m.sort();
        m.dedup();
        m
    }
    /// The maneuvers offered, e.g. `left/right`.
    pub fn label(&self) -> String {
        self.maneuvers()
            .iter()
            .map(|m| m.to_string())
            .collect::<Vec<_>>()
            .join("+")
    }
}

const STEP_M: f64 = 2.0;
const MAX_STEPS: usize = 40;
const LOOK_AHEAD_M: f64 = 16.0;

impl RoadMap {
    /// Deterministic spawn points on off-junction driving lanes, numbered from 0 in lane
    /// order then along each lane.
    pub fn spawn_points(&self, rules: &SpawnRules) -> Vec<SpawnPoint> {
        let mut out: Vec<SpawnPoint> = Vec::new();
        for (i, lane) in self.lanes().iter().enumerate() {
            let len = lane.length_m();
            if lane.in_junction() || len < rules.min_lane_m {
                continue;
            }
            let mut s = rules.start_offset_m.min(0.5 * len);
            while s < len - 1.0 {
                let at = LanePoint {
                    lane: super::LaneIx(i as u32),
                    s_m: s,
                };
                let pose = self.pose_at(at);
                let far = out.iter().all(|o| {
                    (o.pose.position_m - pose.position_m).norm() >= rules.min_separation_m
                });
                if far {
                    out.push(SpawnPoint {
                        index: out.len(),
                        at,
                        pose,
                    });
                }
                s += rules.spacing_m;
            }
        }
        out
    }

    /// Label the branch starting at `first`, forking from `fork`: the heading 16 m into
    /// the branch (first successors) against the heading at the fork.
    pub fn classify_branch(&self, fork: LanePoint, first: LanePoint) -> (Maneuver, f64) {
        let ahead = self
            .walk(first, 2, LOOK_AHEAD_M)
            .last()
            .copied()
            .unwrap_or(first);
        let delta =
            wrap_angle_rad(self.pose_at(ahead).heading_rad - self.pose_at(fork).heading_rad);
        (Maneuver::classify(delta), delta)
    }

    /// The first fork within 40 steps of 2 m ahead of `start`, or `None` (no fork that
    /// close, or a dead end).
    pub fn fork_ahead(&self, start: LanePoint) -> Option<Fork> {
        let mut at = start;
        for steps in 0..MAX_STEPS {
            let next = self.next(at, STEP_M);
            match next.len() {
                0 => return None,
                1 => at = next[0],
                _ => {
                    let branches = next
                        .iter()
                        .map(|&first| {
                            let (maneuver, delta) = self.classify_branch(at, first);
                            Branch {
                                first,
                                maneuver,
                                delta_heading_rad: delta,
                            }
                        })
                        .collect();
                    return Some(Fork {
                        at,
                        steps,
                        branches,
                    });
                }
            }
        }
        None
    }
}
