//! Writes a [`Layout`] as OpenDRIVE 1.4, following the rules measured in
//! docs/maps.md: connecting roads start on the incoming road's reference line
//! with its heading, `laneLink from` names the lane flowing INTO the junction (-k at a
//! road's end, +k at its start), connecting lanes carry predecessor and successor ids,
//! `length` is the exact sum of geometry lengths, nothing is shorter than 1 mm.
//! Numbers are written with fixed precision so regeneration is byte-identical.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt::Write;

use super::layout::{Arm, Layout};
use super::spec::TownSpec;
use crate::geom::{Point2, wrap_angle_rad};
use crate::world::map::Maneuver;

/// A generated town: the OpenDRIVE text and, for each connecting road, the turn it was
/// built to be (used to check the maneuver labels of the map layer).
pub struct Generated {
    /// The OpenDRIVE document.
    pub xodr: String,
    /// The maneuver each connecting road was written to be, by road id.
    pub intended: BTreeMap<String, Maneuver>,
}

enum Geometry {
    Line {
        length: f64,
    },
    Arc {
        length: f64,
        curvature: f64,
    },
    /// Cubic Hermite in the start frame, normalised parameter.
    Poly {
        length: f64,
        u: [f64; 4],
        v: [f64; 4],
    },
}

impl Geometry {
    fn length(&self) -> f64 {
        match self {
            Self::Line { length } | Self::Arc { length, .. } | Self::Poly { length, .. } => *length,
        }
    }
}

/// The curve from pose (p0, h0) to pose (p1, h1): a line if they are aligned, else a
/// cubic Hermite with tangents as long as the chord.
fn hermite(p0: Point2, h0: f64, p1: Point2, h1: f64) -> Geometry {
    let d = p1 - p0;
    let (c, s) = (h0.cos(), h0.sin());
    let (ex, ey) = (d.x * c + d.y * s, -d.x * s + d.y * c);
    let phi = wrap_angle_rad(h1 - h0);
    if ey.abs() < 1e-9 && phi.abs() < 1e-9 {
        return Geometry::Line { length: ex };
    }
    let t = d.norm();
    let u = [
        0.0,
        t,
        -2.0 * t + 3.0 * ex - t * phi.cos(),
        t - 2.0 * ex + t * phi.cos(),
    ];
    let v = [
        0.0,
        0.0,
        3.0 * ey - t * phi.sin(),
        -2.0 * ey + t * phi.sin(),
    ];
    // Arc length by Simpson's rule on |P'(p)|.
    let speed = |p: f64| {
        let du = u[1] + 2.0 * u[2] * p + 3.0 * u[3] * p * p;
        let dv = v[1] + 2.0 * v[2] * p + 3.0 * v[3] * p * p;
        (du * du + dv * dv).sqrt()
    };
    let n = 2000;
    let h = 1.0 / n as f64;
    let mut sum = speed(0.0) + speed(1.0);
    for k in 1..n {
        sum += speed(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    Geometry::Poly {
        length: sum * h / 3.0,
        u,
        v,
    }
}

/// The connecting curve inside a junction of radius r between two arms whose lines
/// meet at the node: straight through is a line of 2r, a turn of delta is the arc
/// tangent to both arms, radius r / tan(|delta| / 2).
fn junction_curve(r: f64, delta: f64) -> Geometry {
    if delta.abs() < 1e-9 {
        Geometry::Line { length: 2.0 * r }
    } else {
        let radius = r / (delta.abs() / 2.0).tan();
        Geometry::Arc {
            length: radius * delta.abs(),
            curvature: delta.signum() / radius,
        }
    }
}

fn intended(delta: f64) -> Maneuver {
    if delta.abs() < 45f64.to_radians() {
        Maneuver::Straight
    } else if delta > 0.0 {
        Maneuver::Left
    } else {
        Maneuver::Right
    }
}

fn f(v: f64) -> String {
    let s = format!("{v:.6}");
    if s == "-0.000000" {
        "0.000000".into()
    } else {
        s
    }
}

struct Writer<'a> {
    spec: &'a TownSpec,
    out: String,
}

impl Writer<'_> {
    fn mark(&mut self, kind: &str, color: &str) {
        let width = if kind == "none" { 0.0 } else { 0.15 };
        let _ = writeln!(
            self.out,
            "          <roadMark sOffset=\"0.000000\" type=\"{kind}\" weight=\"standard\" color=\"{color}\" width=\"{}\" laneChange=\"none\"/>",
            f(width)
        );
    }

    fn lane(
        &mut self,
        id: i32,
        kind: &str,
        width: f64,
        link: Option<(i32, i32)>,
        mark: (&str, &str),
    ) {
        let _ = writeln!(
            self.out,
            "        <lane id=\"{id}\" type=\"{kind}\" level=\"false\">"
        );
        match link {
            Some((p, s)) => {
                let _ = writeln!(
                    self.out,
                    "          <link><predecessor id=\"{p}\"/><successor id=\"{s}\"/></link>"
                );
            }
            None => self.out.push_str("          <link/>\n"),
        }
        let _ = writeln!(
            self.out,
            "          <width sOffset=\"0.000000\" a=\"{}\" b=\"0.000000\" c=\"0.000000\" d=\"0.000000\"/>",
            f(width)
        );
        self.mark(mark.0, mark.1);
        self.out.push_str("        </lane>\n");
    }

    #[allow(clippy::too_many_arguments)]
    fn road(
        &mut self,
        id: &str,
        junction: &str,
        link: &str,
        start: Point2,
        hdg: f64,
        geom: &Geometry,
        connecting: Option<(i32, i32)>,
    ) {
        let length = geom.length();
        let _ = writeln!(
            self.out,
            "  <road name=\"\" length=\"{}\" id=\"{id}\" junction=\"{junction}\">",
            f(length)
        );
        let _ = writeln!(self.out, "    <link>{link}</link>");
        let _ = writeln!(
            self.out,
            "    <type s=\"0.000000\" type=\"town\"><speed max=\"{}\" unit=\"km/h\"/></type>",
            f(self.spec.road.speed_limit_kmh)
        );
        self.plan_view(start, hdg, geom, length);
        self.out.push_str("    <elevationProfile><elevation s=\"0.000000\" a=\"0.000000\" b=\"0.000000\" c=\"0.000000\" d=\"0.000000\"/></elevationProfile>\n");
        self.out
            .push_str("    <lateralProfile/>\n    <lanes>\n      <laneSection s=\"0.000000\">\n");
        self.lanes(connecting);
        self.out
            .push_str("      </laneSection>\n    </lanes>\n  </road>\n");
    }

    /// The `<planView>`: one geometry record of `geom` from `start` at `hdg`.
    fn plan_view(&mut self, start: Point2, hdg: f64, geom: &Geometry, length: f64) {
        self.out.push_str("    <planView>\n");
        let _ = write!(
            self.out,
            "      <geometry s=\"0.000000\" x=\"{}\" y=\"{}\" hdg=\"{}\" length=\"{}\">",
            f(start.x),
            f(start.y),
            f(wrap_angle_rad(hdg)),
            f(length)
        );
        match geom {
            Geometry::Line { .. } => self.out.push_str("<line/>"),
            Geometry::Arc { curvature, .. } => {
                let _ = write!(self.out, "<arc curvature=\"{:.9}\"/>", curvature);
            }
            Geometry::Poly { u, v, .. } => {
                let _ = write!(
                    self.out,
                    "<paramPoly3 aU=\"{}\" bU=\"{}\" cU=\"{}\" dU=\"{}\" aV=\"{}\" bV=\"{}\" cV=\"{}\" dV=\"{}\" pRange=\"normalized\"/>",
                    f(u[0]),
                    f(u[1]),
                    f(u[2]),
                    f(u[3]),
                    f(v[0]),
                    f(v[1]),
                    f(v[2]),
                    f(v[3])
                );
            }
        }
        self.out.push_str("</geometry>\n    </planView>\n");
    }

    /// The lane section's lanes: both directions with markings (and sidewalks) on a road
    /// between junctions, the right lanes only, linked lane by lane, on a connecting road.
    fn lanes(&mut self, connecting: Option<(i32, i32)>) {
        let (n, w) = (
            self.spec.road.lanes_per_direction as i32,
            self.spec.road.lane_width_m,
        );
        let m = self.spec.markings.clone();
        let side_mark = |k: i32| {
            if k < n {
                (m.lane.as_str(), m.lane_color.as_str())
            } else {
                (m.edge.as_str(), m.edge_color.as_str())
            }
        };
        let sidewalk = self.spec.road.sidewalk_width_m;
        match connecting {
            None => {
                self.out.push_str("      <left>\n");
                if sidewalk > 0.0 {
                    self.lane(n + 1, "sidewalk", sidewalk, None, ("none", "standard"));
                }
                for k in (1..=n).rev() {
                    self.lane(k, "driving", w, None, side_mark(k));
                }
                self.out.push_str("      </left>\n      <center>\n        <lane id=\"0\" type=\"none\" level=\"false\">\n          <link/>\n");
                self.mark(&m.centre, &m.centre_color);
                self.out
                    .push_str("        </lane>\n      </center>\n      <right>\n");
                for k in 1..=n {
                    self.lane(-k, "driving", w, None, side_mark(k));
                }
                if sidewalk > 0.0 {
                    self.lane(-(n + 1), "sidewalk", sidewalk, None, ("none", "standard"));
                }
                self.out.push_str("      </right>\n");
            }
            Some((pred_sign, succ_sign)) => {
                self.out.push_str("      <center>\n        <lane id=\"0\" type=\"none\" level=\"false\">\n          <link/>\n");
                self.mark("none", "standard");
                self.out
                    .push_str("        </lane>\n      </center>\n      <right>\n");
                for k in 1..=n {
                    self.lane(
                        -k,
                        "driving",
                        w,
                        Some((pred_sign * k, succ_sign * k)),
                        ("none", "standard"),
                    );
                }
                self.out.push_str("      </right>\n");
            }
        }
    }
}

fn junction_id(node: usize) -> String {
    format!("{}", 1000 + node)
}

impl Writer<'_> {
    /// Every junction's connecting roads (written to the document as they are made) and
    /// the `<junction>` elements that list them, with each connecting road's intended turn.
    fn junctions(&mut self, layout: &Layout) -> (String, BTreeMap<String, Maneuver>) {
        let mut intended_turns = BTreeMap::new();
        let mut junctions = String::new();
        let mut next_road = 10_000;
        for node in 0..layout.nodes.len() {
            let arms = layout.arms(node);
            let jid = junction_id(node);
            let _ = writeln!(junctions, "  <junction id=\"{jid}\" name=\"node {node}\">");
            let mut connection = 0;
            for inc in &arms {
                for out in &arms {
                    if inc.edge == out.edge && inc.at_start == out.at_start {
                        continue;
                    }
                    let h0 = inc.dir_rad + PI;
                    let delta = wrap_angle_rad(out.dir_rad - h0);
                    if delta.abs() > 150f64.to_radians() {
                        continue; // no U-turns
                    }
                    let id = format!("{next_road}");
                    next_road += 1;
                    // Lanes flowing into the junction: -k at the incoming road's end, +k at
                    // its start; lanes flowing out: -k at the outgoing road's start.
                    let from_sign = if inc.at_start { 1 } else { -1 };
                    let to_sign = if out.at_start { -1 } else { 1 };
                    let contact = |at_start: bool| if at_start { "start" } else { "end" };
                    let link = format!(
                        "<predecessor elementType=\"road\" elementId=\"{}\" contactPoint=\"{}\"/><successor elementType=\"road\" elementId=\"{}\" contactPoint=\"{}\"/>",
                        inc.edge + 1,
                        contact(inc.at_start),
                        out.edge + 1,
                        contact(out.at_start)
                    );
                    let start = layout.arm_point(node, inc);
                    self.road(
                        &id,
                        &jid,
                        &link,
                        start,
                        h0,
                        &junction_curve(layout.radius_m, delta),
                        Some((from_sign, to_sign)),
                    );
                    let _ = writeln!(
                        junctions,
                        "    <connection id=\"{connection}\" incomingRoad=\"{}\" connectingRoad=\"{id}\" contactPoint=\"start\">",
                        inc.edge + 1
                    );
                    for k in 1..=self.spec.road.lanes_per_direction as i32 {
                        let _ = writeln!(
                            junctions,
                            "      <laneLink from=\"{}\" to=\"{}\"/>",
                            from_sign * k,
                            -k
                        );
                    }
                    junctions.push_str("    </connection>\n");
                    connection += 1;
                    intended_turns.insert(id, intended(delta));
                }
            }
            junctions.push_str("  </junction>\n");
        }
        (junctions, intended_turns)
    }
}

/// Generate the OpenDRIVE document for a town.
pub fn write(spec: &TownSpec, layout: &Layout) -> Generated {
    let mut w = Writer {
        spec,
        out: String::new(),
    };
    let (lo, hi) = layout.nodes.iter().fold(
        (
            Point2::new(f64::INFINITY, f64::INFINITY),
            Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), p| {
            (
                Point2::new(lo.x.min(p.x), lo.y.min(p.y)),
                Point2::new(hi.x.max(p.x), hi.y.max(p.y)),
            )
        },
    );
    let margin = layout.radius_m + 20.0;
    let _ = writeln!(
        w.out,
        "<?xml version=\"1.0\" standalone=\"yes\"?>\n<OpenDRIVE>"
    );
    let _ = writeln!(
        w.out,
        "  <header revMajor=\"1\" revMinor=\"4\" name=\"{}\" version=\"1.00\" date=\"\" north=\"{}\" south=\"{}\" east=\"{}\" west=\"{}\" vendor=\"roadtest\"/>",
        spec.town.name,
        f(hi.y + margin),
        f(lo.y - margin),
        f(hi.x + margin),
        f(lo.x - margin)
    );
    for (i, e) in layout.edges.iter().enumerate() {
        let arm_a = Arm {
            edge: i,
            at_start: true,
            dir_rad: e.dir_a_rad,
        };
        let arm_b = Arm {
            edge: i,
            at_start: false,
            dir_rad: e.dir_b_rad,
        };
        let (p0, p1) = (layout.arm_point(e.a, &arm_a), layout.arm_point(e.b, &arm_b));
        let geom = hermite(p0, e.dir_a_rad, p1, e.dir_b_rad + PI);
        let link = format!(
            "<predecessor elementType=\"junction\" elementId=\"{}\"/><successor elementType=\"junction\" elementId=\"{}\"/>",
            junction_id(e.a),
            junction_id(e.b)
        );
        w.road(
            &format!("{}", i + 1),
            "-1",
            &link,
            p0,
            e.dir_a_rad,
            &geom,
            None,
        );
    }
    let (junctions, intended_turns) = w.junctions(layout);
    w.out.push_str(&junctions);
    w.out.push_str("</OpenDRIVE>\n");
    Generated {
        xodr: w.out,
        intended: intended_turns,
    }
}
