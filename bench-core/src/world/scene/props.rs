//! Roadside props: buildings set back from the kerb, walls, poles and trees, placed
//! deterministically from the map (same map, same props) on ground that no lane of any
//! type covers. They are static colliders for the vehicle, obstacles for the LiDAR and
//! boxes for the camera.

use std::collections::HashSet;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geom::{Point2, Pose2, Vector2};
use crate::world::map::{RoadMap, Surface};

/// What a prop is; recorded with every collision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PropKind {
    /// A building's footprint.
    Building,
    /// A wall or fence segment.
    Wall,
    /// A light or sign pole.
    Pole,
    /// A tree (trunk and crown).
    Tree,
}

impl PropKind {
    /// The kind's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Building => "building",
            Self::Wall => "wall",
            Self::Pole => "pole",
            Self::Tree => "tree",
        }
    }
}

/// An upright box in the world frame: footprint centre, heading of its length axis,
/// half extents, bottom and top heights, and colour (linear RGB in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropBox {
    /// Centre of the footprint.
    pub center_m: Point2,
    /// Heading of the box's length axis.
    pub heading_rad: f64,
    /// Half the length, metres.
    pub half_length_m: f64,
    /// Half the width, metres.
    pub half_width_m: f64,
    /// Height of the bottom above the ground, metres.
    pub bottom_m: f64,
    /// Height of the top above the ground, metres.
    pub top_m: f64,
    /// Colour, linear RGB in [0, 1].
    pub rgb: [f32; 3],
}

impl PropBox {
    /// The four footprint corners, counter-clockwise.
    pub fn corners(&self) -> [Point2; 4] {
        let pose = Pose2 {
            position_m: self.center_m,
            heading_rad: self.heading_rad,
        };
        let (l, w) = (self.half_length_m, self.half_width_m);
        [
            pose.from_local(-l, -w),
            pose.from_local(l, -w),
            pose.from_local(l, w),
            pose.from_local(-l, w),
        ]
    }

    /// Radius of a circle around the footprint.
    pub fn radius_m(&self) -> f64 {
        self.half_length_m.hypot(self.half_width_m)
    }
}

/// A static obstacle beside the road.
#[derive(Debug, Clone, PartialEq)]
pub struct Prop {
    /// What it is.
    pub kind: PropKind,
    /// One box for most props; a tree is a trunk and a crown.
    pub boxes: Vec<PropBox>,
}

/// Lane-edge spacing between placement attempts.
const STEP_M: f64 = 4.0;
/// Free space kept between a prop and any lane.
const LANE_CLEARANCE_M: f64 = 0.6;
/// Free space kept between a prop and any driving lane: the recovery protocol starts a
/// car up to 3 m off the lane centre turned by up to 30 deg, which reaches 3.3 m past a
/// 3.5 m lane's edge; no trial may start inside a prop.
pub const DRIVING_CLEARANCE_M: f64 = 3.5;
const CELL_M: f64 = 1.0;

struct Placer<'a> {
    map: &'a RoadMap,
    occupied: HashSet<(i64, i64)>,
    props: Vec<Prop>,
}

impl Placer<'_> {
    /// Cells a footprint (grown by `margin_m`) covers, or None if it touches any lane or
    /// another prop. Samples every <= 0.5 m so a 2 m sidewalk cannot slip between samples.
    fn free_cells(&self, b: &PropBox, margin_m: f64) -> Option<Vec<(i64, i64)>> {
        let pose = Pose2 {
            position_m: b.center_m,
            heading_rad: b.heading_rad,
        };
        let (l, w) = (b.half_length_m + margin_m, b.half_width_m + margin_m);
        let (nl, nw) = (
            (2.0 * l / 0.5).ceil() as usize,
            (2.0 * w / 0.5).ceil() as usize,
        );
        let mut cells = Vec::new();
        for i in 0..=nl {
            for j in 0..=nw {
                let p = pose.from_local(
                    -l + 2.0 * l * i as f64 / nl as f64,
                    -w + 2.0 * w * j as f64 / nw as f64,
                );
                let cell = ((p.x / CELL_M).floor() as i64, (p.y / CELL_M).floor() as i64);
                if self.occupied.contains(&cell) {
                    return None;
                }
                // Edge samples carry the lane clearance; interior ones only need to be off-road.
                let edge = i == 0 || j == 0 || i == nl || j == nw;
                if (edge || (i + j) % 2 == 0) && self.map.surface_at(&p) != Surface::OffRoad {
                    return None;
                }
                if edge
                    && self
                        .map
                        .driving_clearance(&p, DRIVING_CLEARANCE_M - margin_m)
                        .is_some()
                {
                    return None;
                }
                cells.push(cell);
            }
        }
        Some(cells)
    }

    fn try_place(&mut self, kind: PropKind, boxes: Vec<PropBox>) -> bool {
        let footprint = boxes[0];
        let margin = LANE_CLEARANCE_M;
        match self.free_cells(&footprint, margin) {
            Some(cells) => {
                self.occupied.extend(cells);
                self.props.push(Prop { kind, boxes });
                true
            }
            None => false,
        }
    }
}

const BUILDING_COLORS: [[f32; 3]; 6] = [
    [0.62, 0.55, 0.46],
    [0.55, 0.33, 0.27],
    [0.58, 0.58, 0.60],
    [0.42, 0.47, 0.55],
    [0.70, 0.66, 0.58],
    [0.48, 0.42, 0.38],
];

/// A stable seed from the map's name, so props depend only on the map.
fn map_seed(map: &RoadMap) -> u64 {
    crate::seed::fnv1a(map.name.as_bytes())
}

/// Where a prop may stand: `out_m` beyond a point of a lane's centre line along the
/// outward normal there, facing the lane's heading.
struct Spot {
    center_m: Point2,
    normal: Vector2,
    out_m: f64,
    heading_rad: f64,
}

impl Placer<'_> {
    /// Draw what stands at `spot` (a building, a tree, a pole, a wall or nothing) and
    /// place it if it fits.
    fn draw_prop(&mut self, rng: &mut ChaCha8Rng, spot: &Spot) {
        let draw: f64 = rng.random();
        let at = |offset: f64| spot.center_m + spot.normal * (spot.out_m + offset);
        let upright = |c: Point2, hl: f64, hw: f64, h: f64, rgb: [f32; 3]| PropBox {
            center_m: c,
            heading_rad: spot.heading_rad,
            half_length_m: hl,
            half_width_m: hw,
            bottom_m: 0.0,
            top_m: h,
            rgb,
        };
        if draw < 0.40 {
            let (hl, hw) = (rng.random_range(4.0..10.0), rng.random_range(4.0..7.0));
            let setback = rng.random_range(2.0..6.0);
            let h = rng.random_range(6.0..24.0);
            let rgb = BUILDING_COLORS[rng.random_range(0..BUILDING_COLORS.len())];
            self.try_place(
                PropKind::Building,
                vec![upright(at(setback + hw), hl, hw, h, rgb)],
            );
        } else if draw < 0.55 {
            let trunk = upright(at(1.8), 0.2, 0.2, 2.6, [0.36, 0.26, 0.17]);
            let r = rng.random_range(1.2..2.2);
            let crown = PropBox {
                half_length_m: r,
                half_width_m: r,
                bottom_m: 2.2,
                top_m: 2.2 + 2.0 * r,
                rgb: [0.20, 0.38, 0.16],
                ..trunk
            };
            // The crown is high above a car's roof; only the trunk needs clearance.
            self.try_place(PropKind::Tree, vec![trunk, crown]);
        } else if draw < 0.65 {
            self.try_place(
                PropKind::Pole,
                vec![upright(at(0.8), 0.12, 0.12, 6.5, [0.30, 0.30, 0.32])],
            );
        } else if draw < 0.75 {
            let hl = rng.random_range(3.0..8.0);
            let h = rng.random_range(1.2..2.4);
            self.try_place(
                PropKind::Wall,
                vec![upright(at(2.2), hl, 0.2, h, [0.52, 0.50, 0.47])],
            );
        }
    }
}

/// Place props along every lane edge that borders open ground.
pub fn place_props(map: &RoadMap) -> Vec<Prop> {
    let mut rng = ChaCha8Rng::seed_from_u64(map_seed(map));
    let mut placer = Placer {
        map,
        occupied: HashSet::new(),
        props: Vec::new(),
    };
    for lane in map.network().lanes() {
        let pts = lane.center.points();
        let tans = lane.center.tangents();
        if pts.len() < 2 {
            continue;
        }
        let mut cum = vec![0.0f64];
        for w in pts.windows(2) {
            let d = ((w[1].x - w[0].x) as f64).hypot((w[1].y - w[0].y) as f64);
            cum.push(cum.last().unwrap() + d);
        }
        let total = *cum.last().unwrap();
        let mut s = 0.5 * STEP_M;
        let mut seg = 0;
        while s < total {
            while seg + 2 < cum.len() && cum[seg + 1] < s {
                seg += 1;
            }
            let t = ((s - cum[seg]) / (cum[seg + 1] - cum[seg]).max(1e-9)).clamp(0.0, 1.0);
            let p = Point2::new(
                pts[seg].x as f64 + t * (pts[seg + 1].x - pts[seg].x) as f64,
                pts[seg].y as f64 + t * (pts[seg + 1].y - pts[seg].y) as f64,
            );
            let tan = Vector2::new(tans[seg].x as f64, tans[seg].y as f64).normalize();
            let half = 0.5 * lane.width_at(s as f32) as f64;
            for side in [-1.0, 1.0] {
                let normal = Vector2::new(-tan.y, tan.x) * side;
                // Only edges that border open ground get props.
                if map.surface_at(&(p + normal * (half + 0.3))) != Surface::OffRoad {
                    continue;
                }
                // Beside a driving lane with no sidewalk, small props stand further out.
                let base = if lane.kind == xodr::LaneType::Driving {
                    2.6
                } else {
                    1.0
                };
                let spot = Spot {
                    center_m: p,
                    normal,
                    out_m: half + base,
                    heading_rad: tan.y.atan2(tan.x),
                };
                placer.draw_prop(&mut rng, &spot);
            }
            s += STEP_M;
        }
    }
    placer.props
}

/// A uniform grid over prop boxes for "what is near this point" queries.
#[derive(Debug, Clone)]
pub struct PropGrid {
    origin: Point2,
    cell_m: f64,
    cols: usize,
    rows: usize,
    /// (prop index, box index) per cell.
    cells: Vec<Vec<(u32, u8)>>,
}

impl PropGrid {
    /// Bin `props` into cells of `cell_m`.
    pub fn new(props: &[Prop], cell_m: f64) -> Self {
        let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for b in props.iter().flat_map(|p| &p.boxes) {
            let r = b.radius_m();
            lo = Point2::new(lo.x.min(b.center_m.x - r), lo.y.min(b.center_m.y - r));
            hi = Point2::new(hi.x.max(b.center_m.x + r), hi.y.max(b.center_m.y + r));
        }
        if props.is_empty() {
            lo = Point2::origin();
            hi = Point2::origin();
        }
        let cols = (((hi.x - lo.x) / cell_m).ceil() as usize).max(1);
        let rows = (((hi.y - lo.y) / cell_m).ceil() as usize).max(1);
        let mut cells = vec![Vec::new(); cols * rows];
        for (pi, p) in props.iter().enumerate() {
            for (bi, b) in p.boxes.iter().enumerate() {
                let r = b.radius_m();
                let c0 = (((b.center_m.x - r - lo.x) / cell_m).floor().max(0.0)) as usize;
                let c1 = (((b.center_m.x + r - lo.x) / cell_m).floor() as usize).min(cols - 1);
                let r0 = (((b.center_m.y - r - lo.y) / cell_m).floor().max(0.0)) as usize;
                let r1 = (((b.center_m.y + r - lo.y) / cell_m).floor() as usize).min(rows - 1);
                for row in r0..=r1 {
                    for col in c0..=c1 {
                        cells[row * cols + col].push((pi as u32, bi as u8));
                    }
                }
            }
        }
        Self {
            origin: lo,
            cell_m,
            cols,
            rows,
            cells,
        }
    }

    /// Boxes whose cells lie within `radius_m` of `p`, each once, in a fixed order.
    pub fn near(&self, p: &Point2, radius_m: f64, out: &mut Vec<(u32, u8)>) {
        out.clear();
        let cell = |v: f64, o: f64, n: usize| -> (usize, usize) {
            let a = ((v - radius_m - o) / self.cell_m).floor();
            let b = ((v + radius_m - o) / self.cell_m).floor();
            (
                a.clamp(0.0, (n - 1) as f64) as usize,
                b.clamp(0.0, (n - 1) as f64) as usize,
            )
        };
        let (c0, c1) = cell(p.x, self.origin.x, self.cols);
        let (r0, r1) = cell(p.y, self.origin.y, self.rows);
        for row in r0..=r1 {
            for col in c0..=c1 {
                out.extend_from_slice(&self.cells[row * self.cols + col]);
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}
