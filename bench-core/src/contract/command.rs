//! The `command` input: CARLA's and conditional imitation learning's high-level command,
//! one-hot over (follow-lane, left, straight, right), for the next fork of the route.

use super::COMMANDS;
use crate::world::map::Maneuver;

/// A high-level command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// No fork within the look-ahead (and not inside a fork's branch): keep the lane.
    FollowLane,
    /// The route turns left at the next fork.
    Left,
    /// The route goes straight across the next fork.
    Straight,
    /// The route turns right at the next fork.
    Right,
}

impl Command {
    /// Every command, in one-hot order.
    pub const ALL: [Self; 4] = [Self::FollowLane, Self::Left, Self::Straight, Self::Right];

    /// The command for the branch a route takes at a fork.
    pub fn at_fork(maneuver: Maneuver) -> Self {
        match maneuver {
            Maneuver::Left => Self::Left,
            Maneuver::Straight => Self::Straight,
            Maneuver::Right => Self::Right,
        }
    }

    /// Its slot in the one-hot vector.
    pub fn index(self) -> usize {
        match self {
            Self::FollowLane => 0,
            Self::Left => 1,
            Self::Straight => 2,
            Self::Right => 3,
        }
    }

    /// The one-hot encoding the policy receives.
    pub fn one_hot(self) -> [f32; COMMANDS] {
        let mut v = [0.0; COMMANDS];
        v[self.index()] = 1.0;
        v
    }

    /// The command a one-hot vector encodes (`None` unless exactly one slot is 1).
    pub fn from_one_hot(v: &[f32]) -> Option<Self> {
        let all = Self::ALL;
        let ones: Vec<usize> = (0..v.len()).filter(|&i| v[i] == 1.0).collect();
        let zeros = v.iter().filter(|&&x| x == 0.0).count();
        match ones[..] {
            [i] if v.len() == COMMANDS && zeros == COMMANDS - 1 => Some(all[i]),
            _ => None,
        }
    }

    /// Its name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::FollowLane => "follow-lane",
            Self::Left => "left",
            Self::Straight => "straight",
            Self::Right => "right",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hot_round_trips() {
        assert_eq!(Command::FollowLane.one_hot(), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(Command::Right.one_hot(), [0.0, 0.0, 0.0, 1.0]);
        for c in [
            Command::FollowLane,
            Command::Left,
            Command::Straight,
            Command::Right,
        ] {
            assert_eq!(Command::from_one_hot(&c.one_hot()), Some(c));
        }
        assert_eq!(Command::from_one_hot(&[1.0, 1.0, 0.0, 0.0]), None);
        assert_eq!(Command::from_one_hot(&[0.0, 0.5, 0.0, 0.0]), None);
        assert_eq!(Command::at_fork(Maneuver::Left), Command::Left);
    }
}
