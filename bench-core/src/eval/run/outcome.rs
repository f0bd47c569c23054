//! The typed vocabulary of an episode's end: how it ended ([`Outcome`]), what made the
//! safety driver step in ([`FailureCause`]) and what the car hit ([`CollisionKind`]).
//! Each type owns the strings it is written as, so no other module spells them.

use serde::{Deserialize, Serialize};

use crate::world::scene::PropKind;

/// What ended a failure-detection rule: the car hit something, left the road, stood
/// still, or drove away from its route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureCause {
    /// A contact started with a prop or another vehicle.
    Collision,
    /// Off the driving lanes longer than the protocol allows.
    OffRoad,
    /// Slower than the stuck speed longer than the protocol allows.
    Stuck,
    /// Farther from the route than the protocol allows.
    Deviation,
}

impl FailureCause {
    /// Every cause, in the order of the `interventions_*` columns.
    pub const ALL: [Self; 4] = [Self::Collision, Self::OffRoad, Self::Stuck, Self::Deviation];

    /// The cause as `episodes.csv` writes it in `outcome`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Collision => "collision",
            Self::OffRoad => "off-road",
            Self::Stuck => "stuck",
            Self::Deviation => "deviation",
        }
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Outcome {
    /// The route's end was reached.
    Completed,
    /// Time ran out first.
    #[default]
    Timeout,
    /// A recovery trial reached the lane in time and held it.
    Recovered,
    /// A recovery trial did not.
    NotRecovered,
    /// The policy returned an error, the wrong number of actions or a non-finite one.
    PolicyFailure,
    /// A failure ended the episode (protocols with `on_failure = "terminate"`, and a
    /// collision in a recovery trial).
    Failed(FailureCause),
}

impl Outcome {
    /// The outcome as `episodes.csv` writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Timeout => "timeout",
            Self::Failed(cause) => cause.as_str(),
            Self::Recovered => "recovered",
            Self::NotRecovered => "not-recovered",
            Self::PolicyFailure => "policy-failure",
        }
    }
}

impl Outcome {
    /// Every outcome.
    pub const ALL: [Self; 9] = [
        Self::Completed,
        Self::Timeout,
        Self::Recovered,
        Self::NotRecovered,
        Self::PolicyFailure,
        Self::Failed(FailureCause::Collision),
        Self::Failed(FailureCause::OffRoad),
        Self::Failed(FailureCause::Stuck),
        Self::Failed(FailureCause::Deviation),
    ];

    /// The outcome `text` names, as [`Outcome::as_str`] writes it.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|o| o.as_str() == text)
    }
}

impl Serialize for Outcome {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Outcome {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Self::parse(&text).ok_or_else(|| {
            let known: Vec<&str> = Self::ALL.iter().map(|o| o.as_str()).collect();
            serde::de::Error::custom(format!(
                "unknown outcome {text:?}: expected one of {}",
                known.join(", ")
            ))
        })
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a collision was with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CollisionKind {
    /// A building's footprint.
    Building,
    /// A wall or fence segment.
    Wall,
    /// A pole (lights, signs).
    Pole,
    /// A tree trunk.
    Tree,
}

impl CollisionKind {
    /// Every kind, in the order of the `collisions_*` columns.
    pub const ALL: [Self; 4] = [Self::Building, Self::Wall, Self::Pole, Self::Tree];
}

impl From<PropKind> for CollisionKind {
    fn from(kind: PropKind) -> Self {
        match kind {
            PropKind::Building => Self::Building,
            PropKind::Wall => Self::Wall,
            PropKind::Pole => Self::Pole,
            PropKind::Tree => Self::Tree,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_are_written_as_the_episode_files_spell_them() {
        let all = [
            (Outcome::Completed, "completed"),
            (Outcome::Timeout, "timeout"),
            (Outcome::Failed(FailureCause::Collision), "collision"),
            (Outcome::Failed(FailureCause::OffRoad), "off-road"),
            (Outcome::Failed(FailureCause::Stuck), "stuck"),
            (Outcome::Failed(FailureCause::Deviation), "deviation"),
            (Outcome::Recovered, "recovered"),
            (Outcome::NotRecovered, "not-recovered"),
            (Outcome::PolicyFailure, "policy-failure"),
        ];
        assert_eq!(all.len(), Outcome::ALL.len());
        assert_eq!(Outcome::parse("crashed"), None);
        for (outcome, text) in all {
            assert_eq!(outcome.as_str(), text);
            assert_eq!(Outcome::parse(text), Some(outcome), "{text} reads back");
        }
    }
}
