//! A uniform grid over driving-lane segments, for heading-aware nearest-lane and
//! on-lane queries. `xodr::RoadNetwork::nearest_lane` ignores heading, which inside
//! junctions (overlapping connecting lanes) picks the wrong lane about half the time.

use std::collections::HashMap;

use super::{DrivingLane, LaneIx};
use crate::geom::Point2;

const CELL_M: f64 = 8.0;

#[derive(Default)]
pub(super) struct LaneGrid {
    cells: HashMap<(i32, i32), Vec<(LaneIx, u32)>>,
}

fn cell_of(x: f64, y: f64) -> (i32, i32) {
    ((x / CELL_M).floor() as i32, (y / CELL_M).floor() as i32)
}

impl LaneGrid {
    pub(super) fn build(lanes: &[DrivingLane]) -> Self {
        let mut cells: HashMap<(i32, i32), Vec<(LaneIx, u32)>> = HashMap::new();
        for (ix, lane) in lanes.iter().enumerate() {
            for seg in 0..lane.points.len() - 1 {
                let (a, b) = (lane.points[seg], lane.points[seg + 1]);
                let pad = 0.5 * lane.widths_m[seg].max(lane.widths_m[seg + 1]);
                let (lo, hi) = (
                    cell_of(a.x.min(b.x) - pad, a.y.min(b.y) - pad),
                    cell_of(a.x.max(b.x) + pad, a.y.max(b.y) + pad),
                );
                for cx in lo.0..=hi.0 {
                    for cy in lo.1..=hi.1 {
                        cells
                            .entry((cx, cy))
                            .or_default()
                            .push((LaneIx(ix as u32), seg as u32));
                    }
                }
            }
        }
        Self { cells }
    }

    /// Every (lane, segment) whose padded box shares a cell with the square of half-size
    /// `radius_m` around `p`. May repeat a segment.
    pub(super) fn candidates(
        &self,
        p: &Point2,
        radius_m: f64,
    ) -> impl Iterator<Item = (LaneIx, u32)> + '_ {
        let (lo, hi) = (
            cell_of(p.x - radius_m, p.y - radius_m),
            cell_of(p.x + radius_m, p.y + radius_m),
        );
        (lo.0..=hi.0)
            .flat_map(move |cx| (lo.1..=hi.1).map(move |cy| (cx, cy)))
            .filter_map(|c| self.cells.get(&c))
            .flatten()
            .copied()
    }
}
