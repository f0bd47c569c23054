//! The paper's windowing (section "Windowing"): a direction label per frame from the
//! expert's steering, 5-frame windows kept only where one direction covers at least 60 %
//! of the frames, and the split per recording and per direction (the first 70 % of a
//! recording's windows of each direction train, the rest validate).

/// The per-frame direction: left if steer <= -0.08, right if steer >= 0.08 (contract
/// steer, positive = right), straight otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Direction {
    /// Steering left.
    Left,
    /// Straight.
    Straight,
    /// Steering right.
    Right,
}

/// |steer| above this labels a frame left or right.
pub const DIRECTION_THRESHOLD: f32 = 0.08;
/// Frames per window (the policy's history K).
pub const WINDOW: usize = 5;
/// A window's majority direction must cover this share of its frames.
pub const MIN_MAJORITY: f64 = 0.6;
/// Share of each recording's windows of a direction that train.
pub const TRAIN_SHARE: f64 = 0.7;

impl Direction {
    /// The label of one frame's steering.
    pub fn of_steer(steer: f32) -> Self {
        if steer <= -DIRECTION_THRESHOLD {
            Self::Left
        } else if steer >= DIRECTION_THRESHOLD {
            Self::Right
        } else {
            Self::Straight
        }
    }

    /// The label's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Left => "left",
            Self::Straight => "straight",
            Self::Right => "right",
        }
    }

    /// Every direction.
    pub const ALL: [Self; 3] = [Self::Left, Self::Straight, Self::Right];
}

/// A kept window: frames `end + 1 - WINDOW ..= end` of one recording, and its label.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// Its last frame.
    pub end: usize,
    /// Its label.
    pub direction: Direction,
}

/// Every window [t - 4, t] of a recording whose majority direction covers >= 60 %. The
/// first four windows repeat frame 0 where they reach before it (the deployment loop's
/// history after a reset: see `batch::window_frames`).
pub fn windows(labels: &[Direction]) -> Vec<Window> {
    let mut out = Vec::new();
    for end in 0..labels.len() {
        let frames: Vec<Direction> = (0..WINDOW)
            .map(|t| labels[(end + t + 1).saturating_sub(WINDOW)])
            .collect();
        let (best, count) = Direction::ALL
            .iter()
            .map(|d| (*d, frames.iter().filter(|l| *l == d).count()))
            .max_by_key(|(d, c)| (*c, std::cmp::Reverse(*d)))
            .expect("three directions");
        if count as f64 >= MIN_MAJORITY * WINDOW as f64 - 1e-9 {
            out.push(Window {
                end,
                direction: best,
            });
        }
    }
    out
}

/// Split one recording's windows: per direction, the first floor(70 %) (by time)
/// train and the rest validate. Both halves keep time order.
pub fn per_direction_holdout(windows: &[Window]) -> (Vec<Window>, Vec<Window>) {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for d in Direction::ALL {
        let of: Vec<Window> = windows
            .iter()
            .copied()
            .filter(|w| w.direction == d)
            .collect();
        let n_train = (TRAIN_SHARE * of.len() as f64).floor() as usize;
        train.extend_from_slice(&of[..n_train]);
        val.extend_from_slice(&of[n_train..]);
    }
    train.sort_by_key(|w| w.end);
    val.sort_by_key(|w| w.end);
    (train, val)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Direction::{Left as L, Right as R, Straight as S};

    #[test]
    fn labels_follow_the_seeds_thresholds() {
        assert_eq!(Direction::of_steer(-0.08), L);
        assert_eq!(Direction::of_steer(-0.0799), S);
        assert_eq!(Direction::of_steer(0.0799), S);
        assert_eq!(Direction::of_steer(0.08), R);
    }

    #[test]
    fn windows_need_a_sixty_percent_majority() {
        // Windows ending at 0..=3 repeat frame 0: S S S S S, ..., S S S S L: kept.
        // Frames 0..=4: S S S L L -> straight 3/5 = 60 %: kept.
        // Frames 1..=5: S S L L R -> best 2/5: dropped.
        // Frames 2..=6: S L L R R -> dropped; 3..=7: L L R R R -> right 3/5: kept.
        let labels = [S, S, S, L, L, R, R, R];
        let w = windows(&labels);
        let padded = (0..4).map(|end| Window { end, direction: S });
        assert_eq!(
            w,
            padded
                .chain([
                    Window {
                        end: 4,
                        direction: S
                    },
                    Window {
                        end: 7,
                        direction: R
                    }
                ])
                .collect::<Vec<_>>()
        );
        assert_eq!(
            windows(&labels[..1]).len(),
            1,
            "one frame is a padded window"
        );
        assert!(windows(&[]).is_empty());
    }

    #[test]
    fn split_is_per_direction_and_in_time_order() {
        let mut w: Vec<Window> = (0..10).map(|end| Window { end, direction: S }).collect();
        w.extend((10..13).map(|end| Window { end, direction: L }));
        let (train, val) = per_direction_holdout(&w);
        // Straight: 7 of 10 train; left: floor(0.7 x 3) = 2 of 3 train.
        assert_eq!(train.iter().filter(|x| x.direction == S).count(), 7);
        assert_eq!(
            train
                .iter()
                .filter(|x| x.direction == L)
                .map(|x| x.end)
                .collect::<Vec<_>>(),
            vec![10, 11]
        );
        assert_eq!(
            val.iter().map(|x| x.end).collect::<Vec<_>>(),
            vec![7, 8, 9, 12]
        );
    }
}
