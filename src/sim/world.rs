//! The simulated 2D world: vertical walls (line segments, infinitely tall), solid box obstacles,
//! and a floor painted with per-region tile patterns.
//!
//! World coordinates are metres; the robot starts at the world origin facing +x, so the world
//! frame equals the frame a SLAM run anchors at the first pose.

use serde::{Deserialize, Serialize};

/// An axis-aligned rectangle, metres: `[x_min, y_min, x_max, y_max]`.
pub type Rect = [f64; 4];

/// RGB colour, 0–255 per channel.
pub type Rgb = [u8; 3];

/// A vertical wall between two floor points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    /// Start point (m).
    pub a: [f64; 2],
    /// End point (m).
    pub b: [f64; 2],
    /// Paint colour seen by the RGB camera.
    pub color: Rgb,
}

/// A solid box obstacle (cabinet, pillar) from floor to ceiling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxObstacle {
    /// Footprint (m).
    pub rect: Rect,
    pub color: Rgb,
}

/// A floor region with a two-colour checker of square tiles. The first region containing a
/// point decides its colour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FloorRegion {
    pub rect: Rect,
    /// Tile edge (m); tiles are aligned to multiples of it in world coordinates.
    pub tile_m: f64,
    pub colors: [Rgb; 2],
}

/// A complete world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub name: String,
    /// The building's inside (m): cells here that are not walls or boxes are free space.
    pub interior: Rect,
    /// Wall segments.
    pub walls: Vec<Wall>,
    /// Solid obstacles.
    pub boxes: Vec<BoxObstacle>,
    /// Painted floor regions, first match wins.
    pub floor: Vec<FloorRegion>,
    /// Floor colour outside every region (outdoors, seen through the open door).
    pub outside_color: Rgb,
    /// The route, followed in order by [`crate::sim::motion`]; the robot starts at
    /// `waypoints[0]` (the origin) facing +x.
    pub waypoints: Vec<[f64; 2]>,
}

/// One wall face (walls and box edges together), what the ray caster tests.
#[derive(Clone, Copy, Debug)]
pub struct Face {
    pub a: [f64; 2],
    pub b: [f64; 2],
    pub color: Rgb,
}

/// Offset (m) of every wall and box face of the built-in worlds from the 5 cm map lattice
/// (whose cell borders lie on multiples of 5 cm from the start pose). A face on a cell
/// border would be split between the two cells by any range noise and belongs to neither
/// in the ground truth; half a cell off, each face runs through the middle of one row of
/// cells, so the ground-truth occupancy of the world is unambiguous.
pub const FACE_OFFSET_M: f64 = 0.025;

/// The names [`World::builtin`] knows.
pub const BUILTIN_WORLDS: &[&str] = &["office", "hall"];

fn checker(rect: Rect, tile_m: f64, a: Rgb, b: Rgb) -> FloorRegion {
    FloorRegion {
        rect,
        tile_m,
        colors: [a, b],
    }
}

/// Walls around `rect`, leaving the gaps listed per side: (side, from, to) with side 0 = south
/// (y = y_min), 1 = east, 2 = north, 3 = west and from/to along the side's axis.
fn rect_walls(rect: Rect, gaps: &[(usize, f64, f64)], color: Rgb, walls: &mut Vec<Wall>) {
    let [x0, y0, x1, y1] = rect;
    let sides = [
        ([x0, y0], [x1, y0]),
        ([x1, y0], [x1, y1]),
        ([x0, y1], [x1, y1]),
        ([x0, y0], [x0, y1]),
    ];
    for (side, (a, b)) in sides.iter().enumerate() {
        let axis = if side % 2 == 0 { 0 } else { 1 };
        let mut cuts: Vec<(f64, f64)> = gaps
            .iter()
            .filter(|g| g.0 == side)
            .map(|g| (g.1, g.2))
            .collect();
        cuts.sort_by(|p, q| p.0.total_cmp(&q.0));
        let mut start = a[axis];
        let mut push = |from: f64, to: f64| {
            if to - from > 1e-9 {
                let mut pa = *a;
                let mut pb = *b;
                pa[axis] = from;
                pb[axis] = to;
                walls.push(Wall {
                    a: pa,
                    b: pb,
                    color,
                });
            }
        };
        for (from, to) in cuts {
            push(start, from);
            start = to;
        }
        push(start, b[axis]);
    }
}

impl World {
    /// The world with every wall, box and the building outline moved by `[dx, dy]` (m); the
    /// floor pattern and the route stay.
    pub fn shifted(mut self, [dx, dy]: [f64; 2]) -> Self {
        let shift_rect = |r: &mut Rect| *r = [r[0] + dx, r[1] + dy, r[2] + dx, r[3] + dy];
        shift_rect(&mut self.interior);
        for wall in &mut self.walls {
            wall.a = [wall.a[0] + dx, wall.a[1] + dy];
            wall.b = [wall.b[0] + dx, wall.b[1] + dy];
        }
        for bx in &mut self.boxes {
            shift_rect(&mut bx.rect);
        }
        self
    }

    /// A built-in world by name (see [`BUILTIN_WORLDS`]).
    pub fn builtin(name: &str) -> Option<World> {
        match name {
            "office" => Some(Self::office()),
            "hall" => Some(Self::hall()),
            _ => None,
        }
    }

    /// The default: a 13 m × 9 m building with a ring corridor around two rooms (doors into
    /// both), cabinets and pillars, an open outside door (max-range LiDAR returns), and a
    /// different tile pattern on each corridor side. The route is one loop (32 m) plus 5 m
    /// of overlap past the start.
    pub fn office() -> World {
        let interior = [-1.5, -1.5, 11.5, 7.5];
        let mut walls = Vec::new();
        // Outer walls, open door on the east side at y ∈ [4.9, 5.9].
        rect_walls(interior, &[(1, 4.9, 5.9)], [205, 200, 190], &mut walls);
        // Central block with two rooms: doors south (x 3.2–4.2) and north (x 6.2–7.2).
        rect_walls(
            [1.5, 1.5, 8.5, 4.5],
            &[(0, 3.2, 4.2), (2, 6.2, 7.2)],
            [170, 185, 205],
            &mut walls,
        );
        walls.push(Wall {
            a: [5.0, 1.5],
            b: [5.0, 4.5],
            color: [190, 170, 200],
        });
        let boxes = vec![
            BoxObstacle {
                rect: [2.5, -1.5, 3.4, -1.0],
                color: [120, 80, 50],
            },
            BoxObstacle {
                rect: [6.0, 7.0, 7.2, 7.5],
                color: [90, 90, 130],
            },
            BoxObstacle {
                rect: [10.65, 2.6, 10.95, 2.9],
                color: [60, 60, 60],
            },
            BoxObstacle {
                rect: [-1.05, 3.1, -0.75, 3.4],
                color: [60, 60, 60],
            },
            BoxObstacle {
                rect: [6.2, 2.2, 7.0, 2.8],
                color: [140, 40, 40],
            },
            BoxObstacle {
                rect: [-1.5, 6.3, -0.9, 7.5],
                color: [100, 120, 60],
            },
        ];
        let floor = vec![
            checker([-1.5, -1.5, 11.5, 1.5], 0.5, [200, 60, 50], [235, 225, 200]),
            checker([8.5, 1.5, 11.5, 7.5], 0.5, [50, 90, 180], [230, 200, 60]),
            checker([-1.5, 4.5, 8.5, 7.5], 0.5, [60, 150, 80], [240, 240, 240]),
            checker([-1.5, 1.5, 1.5, 4.5], 0.5, [230, 130, 40], [110, 110, 110]),
            checker([1.5, 1.5, 5.0, 4.5], 1.0, [130, 70, 160], [240, 180, 200]),
            checker([5.0, 1.5, 8.5, 4.5], 0.25, [40, 160, 160], [220, 210, 170]),
        ];
        World {
            name: "office".into(),
            interior,
            walls,
            boxes,
            floor,
            outside_color: [80, 120, 60],
            waypoints: vec![
                [0.0, 0.0],
                [10.0, 0.0],
                [10.0, 6.0],
                [0.0, 6.0],
                [0.0, 0.0],
                [5.0, 0.0],
            ],
        }
        .shifted([FACE_OFFSET_M; 2])
    }

    /// A smaller single-room world (8 m × 6 m) with four pillars, for quick experiments.
    pub fn hall() -> World {
        let interior = [-1.5, -1.5, 6.5, 4.5];
        let mut walls = Vec::new();
        rect_walls(interior, &[(2, 2.0, 3.0)], [205, 200, 190], &mut walls);
        let pillar = |x: f64, y: f64| BoxObstacle {
            rect: [x - 0.2, y - 0.2, x + 0.2, y + 0.2],
            color: [70, 70, 70],
        };
        World {
            name: "hall".into(),
            interior,
            walls,
            boxes: vec![
                pillar(1.5, 1.5),
                pillar(3.5, 1.5),
                BoxObstacle {
                    rect: [5.8, -1.5, 6.5, -0.5],
                    color: [120, 80, 50],
                },
            ],
            floor: vec![
                checker([-1.5, -1.5, 2.5, 4.5], 0.5, [200, 60, 50], [235, 225, 200]),
                checker([2.5, -1.5, 6.5, 4.5], 0.5, [50, 90, 180], [230, 200, 60]),
            ],
            outside_color: [80, 120, 60],
            waypoints: vec![
                [0.0, 0.0],
                [5.0, 0.0],
                [5.0, 3.0],
                [0.0, 3.0],
                [0.0, 0.0],
                [2.5, 0.0],
            ],
        }
        .shifted([FACE_OFFSET_M; 2])
    }

    /// Every wall face: the walls and the four edges of each box.
    pub fn faces(&self) -> Vec<Face> {
        let mut faces: Vec<Face> = self
            .walls
            .iter()
            .map(|w| Face {
                a: w.a,
                b: w.b,
                color: w.color,
            })
            .collect();
        for bx in &self.boxes {
            let [x0, y0, x1, y1] = bx.rect;
            let corners = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
            for i in 0..4 {
                faces.push(Face {
                    a: corners[i],
                    b: corners[(i + 1) % 4],
                    color: bx.color,
                });
            }
        }
        faces
    }

    /// Floor colour at (x, y).
    pub fn floor_color(&self, x: f64, y: f64) -> Rgb {
        for region in &self.floor {
            let [x0, y0, x1, y1] = region.rect;
            if x >= x0 && x < x1 && y >= y0 && y < y1 {
                let parity =
                    ((x / region.tile_m).floor() as i64 + (y / region.tile_m).floor() as i64) & 1;
                return region.colors[parity as usize];
            }
        }
        self.outside_color
    }

    /// True if (x, y) lies inside a box obstacle.
    pub fn inside_box(&self, x: f64, y: f64) -> bool {
        self.boxes.iter().any(|b| {
            let [x0, y0, x1, y1] = b.rect;
            x >= x0 && x <= x1 && y >= y0 && y <= y1
        })
    }

    /// True if (x, y) lies inside the building.
    pub fn inside_building(&self, x: f64, y: f64) -> bool {
        let [x0, y0, x1, y1] = self.interior;
        x >= x0 && x <= x1 && y >= y0 && y <= y1
    }
}

/// The first face hit by the ray `origin + t·(cos, sin)`, t > 0: (distance m, face index).
pub fn cast_ray(faces: &[Face], origin: [f64; 2], cos: f64, sin: f64) -> Option<(f64, usize)> {
    let mut best_t = f64::INFINITY;
    let mut best_face = usize::MAX;
    for (i, f) in faces.iter().enumerate() {
        // Solve origin + t·d = a + s·(b − a), s ∈ [0, 1], t > 0, with one reciprocal.
        let ex = f.b[0] - f.a[0];
        let ey = f.b[1] - f.a[1];
        let denom = cos * ey - sin * ex;
        if denom.abs() < 1e-12 {
            continue;
        }
        let inv = 1.0 / denom;
        let wx = f.a[0] - origin[0];
        let wy = f.a[1] - origin[1];
        let t = (wx * ey - wy * ex) * inv;
        if t <= 1e-9 || t >= best_t {
            continue;
        }
        let s = (wx * sin - wy * cos) * inv;
        if (0.0..=1.0).contains(&s) {
            best_t = t;
            best_face = i;
        }
    }
    (best_face != usize::MAX).then_some((best_t, best_face))
}

/// Distance (m) from p to the segment a–b.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ex = b[0] - a[0];
    let ey = b[1] - a[1];
    let len2 = ex * ex + ey * ey;
    let s = if len2 > 0.0 {
        (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let dx = p[0] - (a[0] + s * ex);
    let dy = p[1] - (a[1] + s * ey);
    (dx * dx + dy * dy).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_nearest_wall() {
        let w = World::office();
        let faces = w.faces();
        // From the origin facing −y: the south outer wall at y = −1.5 + FACE_OFFSET_M.
        let (t, _) = cast_ray(&faces, [0.0, 0.0], 0.0, -1.0).unwrap();
        assert!((t - (1.5 - FACE_OFFSET_M)).abs() < 1e-12, "{t}");
        // Facing +y from (0, 0): the west corridor pillar is at x ∈ [−1.05, −0.75], so the
        // first hit is the north outer wall at y = 7.5.
        let (t, _) = cast_ray(&faces, [0.0, 0.0], 0.0, 1.0).unwrap();
        assert!((t - (7.5 + FACE_OFFSET_M)).abs() < 1e-12, "{t}");
    }

    #[test]
    fn open_door_lets_rays_out() {
        let w = World::office();
        let faces = w.faces();
        assert!(cast_ray(&faces, [10.0, 5.4], 1.0, 0.0).is_none());
    }

    #[test]
    fn floor_pattern_alternates() {
        let w = World::office();
        assert_eq!(w.floor_color(0.25, 0.25), [200, 60, 50]);
        assert_eq!(w.floor_color(0.75, 0.25), [235, 225, 200]);
        assert_eq!(w.floor_color(20.0, 20.0), w.outside_color);
    }

    #[test]
    fn route_is_collision_free() {
        for name in BUILTIN_WORLDS {
            let w = World::builtin(name).unwrap();
            let faces = w.faces();
            for pair in w.waypoints.windows(2) {
                for k in 0..=100 {
                    let s = k as f64 / 100.0;
                    let p = [
                        pair[0][0] + s * (pair[1][0] - pair[0][0]),
                        pair[0][1] + s * (pair[1][1] - pair[0][1]),
                    ];
                    let clearance = faces
                        .iter()
                        .map(|f| point_segment_distance(p, f.a, f.b))
                        .fold(f64::INFINITY, f64::min);
                    assert!(clearance > 0.5, "{name}: {p:?} clearance {clearance}");
                }
            }
        }
    }
}
