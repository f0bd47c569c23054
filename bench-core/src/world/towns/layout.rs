//! From a spec to a planar layout: nodes (junction centres), the arms leaving each node
//! and the roads joining arms. Pure geometry; no OpenDRIVE here.

use std::collections::VecDeque;
use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::spec::{GridSection, TownSpec};
use crate::config::ConfigError;
use crate::geom::{Point2, Vector2, wrap_angle_rad};

/// One road between two nodes: it starts at node `a`'s arm and ends at node `b`'s arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// Start node.
    pub a: usize,
    /// End node.
    pub b: usize,
    /// Direction of the arm leaving `a` into the road, and of the arm leaving `b`.
    pub dir_a_rad: f64,
    /// Direction of the arm leaving `b` into the road.
    pub dir_b_rad: f64,
}

/// A town's graph: nodes (junctions) and the roads between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Node positions.
    pub nodes: Vec<Point2>,
    /// Roads between nodes.
    pub edges: Vec<Edge>,
    /// Junction radius: roads start this far from a node, metres.
    pub radius_m: f64,
}

/// An arm of a node: the edge and whether the node is that edge's start (`a`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    /// The edge.
    pub edge: usize,
    /// Whether the node is the edge's start.
    pub at_start: bool,
    /// Direction of the arm leaving the node.
    pub dir_rad: f64,
}

/// The grid's nodes with their jitter, and each node's rotation of its arms; both drawn
/// per node in row order from `rng`.
fn jittered_nodes(
    g: &GridSection,
    rng: &mut ChaCha8Rng,
    (cols, rows): (usize, usize),
    (e1, e2): (Vector2, Vector2),
) -> (Vec<Point2>, Vec<f64>) {
    let cum = |blocks: &[f64], k: usize| blocks[..k].iter().sum::<f64>();
    let mut nodes = Vec::with_capacity(cols * rows);
    let mut rotation = Vec::with_capacity(cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            let base = Point2::origin() + e1 * cum(&g.block_x_m, c) + e2 * cum(&g.block_y_m, r);
            // Draw both numbers for every node so a zero jitter does not shift the
            // stream that rotations read.
            let jx: f64 = rng.random_range(-1.0..=1.0);
            let jy: f64 = rng.random_range(-1.0..=1.0);
            let rot: f64 = rng.random_range(-1.0..=1.0);
            nodes.push(base + Vector2::new(jx, jy) * g.jitter_m);
            rotation.push(rot * g.rotation_deg.to_radians());
        }
    }
    (nodes, rotation)
}

/// Every removed edge names two neighbouring nodes of the grid.
fn check_removed(g: &GridSection, path: &str, cols: usize, rows: usize) -> Result<(), ConfigError> {
    for e in &g.removed_edges {
        let (a, b) = (e[0].min(e[1]), e[0].max(e[1]));
        let neighbours = b < cols * rows && ((b == a + 1 && a / cols == b / cols) || b == a + cols);
        if !neighbours {
            return Err(ConfigError::Value {
                path: path.to_owned(),
                key: "grid.removed_edges".into(),
                message: format!(
                    "[{}, {}] is not a pair of neighbouring nodes of the {cols}x{rows} grid",
                    e[0], e[1]
                ),
            });
        }
    }
    Ok(())
}

impl Layout {
    /// The layout of `spec`; `path` names the spec in errors.
    pub fn from_spec(spec: &TownSpec, path: &str) -> Result<Self, ConfigError> {
        let g = &spec.grid;
        let mut rng = ChaCha8Rng::seed_from_u64(spec.town.seed);
        let (cols, rows) = (g.block_x_m.len() + 1, g.block_y_m.len() + 1);
        let alpha = g.axis_angle_deg.to_radians();
        let (e1, e2) = (
            Vector2::new(1.0, 0.0),
            Vector2::new(alpha.cos(), alpha.sin()),
        );
        let (nodes, rotation) = jittered_nodes(g, &mut rng, (cols, rows), (e1, e2));
        let idx = |r: usize, c: usize| r * cols + c;
        let removed = |a: usize, b: usize| {
            g.removed_edges
                .iter()
                .any(|e| (e[0] == a && e[1] == b) || (e[0] == b && e[1] == a))
        };
        check_removed(g, path, cols, rows)?;
        let bow = g.bow_deg.to_radians();
        let centre =
            nodes.iter().fold(Vector2::zeros(), |acc, p| acc + p.coords) / nodes.len() as f64;
        let mut edges = Vec::new();
        let mut push_edge = |a: usize, b: usize, axis: Vector2, perimeter: bool| {
            if removed(a, b) {
                return;
            }
            let base = axis.y.atan2(axis.x);
            let (mut da, mut db) = (base + rotation[a], base + PI + rotation[b]);
            if perimeter && bow > 0.0 {
                // Turn both arms toward the outside of the town so the road bows out.
                let mid = (nodes[a].coords + nodes[b].coords) * 0.5;
                let out = mid - centre;
                let toward = |dir: f64| {
                    let u = Vector2::new(dir.cos(), dir.sin());
                    (u.x * out.y - u.y * out.x).signum()
                };
                da += toward(da) * bow;
                db += toward(db) * bow;
            }
            edges.push(Edge {
                a,
                b,
                dir_a_rad: wrap_angle_rad(da),
                dir_b_rad: wrap_angle_rad(db),
            });
        };
        for r in 0..rows {
            for c in 0..cols {
                if c + 1 < cols {
                    push_edge(idx(r, c), idx(r, c + 1), e1, r == 0 || r + 1 == rows);
                }
                if r + 1 < rows {
                    push_edge(idx(r, c), idx(r + 1, c), e2, c == 0 || c + 1 == cols);
                }
            }
        }
        let layout = Self {
            nodes,
            edges,
            radius_m: spec.road.junction_radius_m,
        };
        layout.check_connected(path)?;
        Ok(layout)
    }

    /// Arms of node `n`, sorted by direction.
    pub fn arms(&self, n: usize) -> Vec<Arm> {
        let mut arms: Vec<Arm> = self
            .edges
            .iter()
            .enumerate()
            .flat_map(|(i, e)| {
                let mut v = Vec::new();
                if e.a == n {
                    v.push(Arm {
                        edge: i,
                        at_start: true,
                        dir_rad: e.dir_a_rad,
                    });
                }
                if e.b == n {
                    v.push(Arm {
                        edge: i,
                        at_start: false,
                        dir_rad: e.dir_b_rad,
                    });
                }
                v
            })
            .collect();
        arms.sort_by(|x, y| x.dir_rad.total_cmp(&y.dir_rad));
        arms
    }

    /// Where an arm's road begins: `radius_m` out from the node along the arm.
    pub fn arm_point(&self, n: usize, arm: &Arm) -> Point2 {
        self.nodes[n] + Vector2::new(arm.dir_rad.cos(), arm.dir_rad.sin()) * self.radius_m
    }

    /// Every node needs two arms (no dead ends, so the lane graph is strongly
    /// connected) and every node must be reachable.
    fn check_connected(&self, path: &str) -> Result<(), ConfigError> {
        let n = self.nodes.len();
        if let Some(lonely) = (0..n).find(|&k| self.arms(k).len() < 2) {
            return Err(ConfigError::Value {
                path: path.to_owned(),
                key: "grid.removed_edges".into(),
                message: format!("node {lonely} would keep fewer than two roads (a dead end)"),
            });
        }
        let mut seen = vec![false; n];
        let mut queue = VecDeque::from([0]);
        seen[0] = true;
        while let Some(k) = queue.pop_front() {
            for e in &self.edges {
                for (from, to) in [(e.a, e.b), (e.b, e.a)] {
                    if from == k && !seen[to] {
                        seen[to] = true;
                        queue.push_back(to);
                    }
                }
            }
        }
        if let Some(cut) = seen.iter().position(|s| !s) {
            return Err(ConfigError::Value {
                path: path.to_owned(),
                key: "grid.removed_edges".into(),
                message: format!("node {cut} is cut off from the rest of the town"),
            });
        }
        Ok(())
    }
}
