//! Contacts between cars: footprints that overlap, except where the real town has the
//! lanes at different heights.

use super::Traffic;
use crate::geom::Pose2;

impl Traffic {
    /// Whether cars `i` and `j` are on lanes of different roads outside junctions that
    /// do not lead into one another: lanes that cross without a junction pass over or
    /// under each other in the real town (CARLA Town04's motorway bridges), though
    /// roadtest's ground is flat. Such an overlap is not a contact.
    pub(super) fn grade_separated(&self, i: usize, j: usize) -> bool {
        let map = self.map();
        let (a, b) = (self.cars[i].centre.lane, self.cars[j].centre.lane);
        let (la, lb) = (map.lane(a), map.lane(b));
        !la.in_junction()
            && !lb.in_junction()
            && la.road_od_id != lb.road_od_id
            && !la.successors.contains(&b)
            && !la.predecessors.contains(&b)
    }

    /// Count contact starts between cars (footprints overlapping).
    pub(super) fn count_contacts(&mut self) {
        let v = &self.cfg.vehicle;
        let (hl, hw) = (0.5 * v.length_m, 0.5 * v.width_m);
        let reach = 2.0 * (hl * hl + hw * hw).sqrt();
        let mut now = Vec::new();
        for i in 0..self.cars.len() {
            for j in i + 1..self.cars.len() {
                let (a, b) = (&self.cars[i].pose, &self.cars[j].pose);
                if (a.position_m - b.position_m).norm() < reach
                    && boxes_overlap(a, b, hl, hw)
                    && !self.grade_separated(i, j)
                {
                    now.push((i, j));
                }
            }
        }
        self.car_car_contacts += now.iter().filter(|p| !self.touching.contains(p)).count() as u64;
        self.touching = now;
    }
}

/// Whether two equal rectangles (half length `hl`, half width `hw`) at poses `a` and `b`
/// overlap (separating axis test on the four edge normals).
pub fn boxes_overlap(a: &Pose2, b: &Pose2, hl: f64, hw: f64) -> bool {
    let axes = |p: &Pose2| {
        let (c, s) = (p.heading_rad.cos(), p.heading_rad.sin());
        [
            crate::geom::Vector2::new(c, s),
            crate::geom::Vector2::new(-s, c),
        ]
    };
    let (aa, ba) = (axes(a), axes(b));
    let d = b.position_m - a.position_m;
    aa.iter().chain(ba.iter()).all(|n| {
        let ra = hl * aa[0].dot(n).abs() + hw * aa[1].dot(n).abs();
        let rb = hl * ba[0].dot(n).abs() + hw * ba[1].dot(n).abs();
        d.dot(n).abs() <= ra + rb
    })
}
