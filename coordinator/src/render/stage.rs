//! What a replay shows: the solids of a job's scene and where each stands at every recorded
//! step, read from the episode's sensor columns (a robot's bodies report their centre and roll,
//! pitch, yaw; a cart-pole its x and θ).

use super::mesh::Solid;
use protocol::robot::{Robot, Shape};
use protocol::scene::{CartPole, Scene};
use protocol::Job;
use worker::Episode;

/// A position and a rotation (columns: the solid's x, y, z axes in the world), z up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    pub rotation: [[f64; 3]; 3],
}

impl Pose {
    pub fn at(position: [f64; 3]) -> Self {
        Pose {
            position,
            rotation: rpy([0.0; 3]),
        }
    }

    /// A point of the solid's frame in the world.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        [0, 1, 2].map(|i| self.position[i] + r[0][i] * p[0] + r[1][i] * p[1] + r[2][i] * p[2])
    }

    /// A direction of the solid's frame in the world.
    pub fn turn(&self, v: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        [0, 1, 2].map(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
    }
}

/// The rotation of roll, pitch, yaw applied about the world's x, then y, then z (the
/// simulator's convention), as columns.
pub fn rpy(angles: [f64; 3]) -> [[f64; 3]; 3] {
    let rows = protocol::pose::Pose::of_rpy(angles, [0.0; 3]).r;
    [0, 1, 2].map(|c| [0, 1, 2].map(|r| rows[r][c]))
}

/// A solid of the scene and how it is painted.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    pub name: String,
    pub solid: Solid,
    pub color: [u8; 3],
    /// 255 opaque; targets and bodies that collide with nothing are see-through.
    pub alpha: u8,
}

/// One recorded step: the simulated time, every part's pose, and the point the camera follows.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub time: f64,
    pub poses: Vec<Pose>,
    pub focus: [f64; 3],
}

/// A replay ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    pub parts: Vec<Part>,
    /// The ground plane's height, if the scene has one.
    pub ground: Option<f64>,
    pub frames: Vec<Frame>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StageError {
    #[error("the episode has no column `{0}`")]
    Column(String),
    #[error("scene kind `{0}` has nothing to draw")]
    Nothing(&'static str),
    #[error("the episode has no rows")]
    Empty,
}

/// Body colours, in turn (a muted qualitative palette).
const PALETTE: [[u8; 3]; 8] = [
    [70, 110, 190],
    [220, 140, 50],
    [90, 160, 90],
    [190, 80, 80],
    [140, 110, 180],
    [150, 120, 90],
    [210, 120, 170],
    [100, 170, 180],
];
const GREY: [u8; 3] = [150, 150, 155];
const TARGET: [u8; 3] = [230, 40, 40];

impl Stage {
    /// The stage of `episode`, a replay of `job`.
    pub fn of(job: &Job, episode: &Episode) -> Result<Stage, StageError> {
        Self::of_rows(job, &episode.columns, &episode.rows)
    }

    /// The stage of a replay of `job` recorded as `columns` and `rows` (an episode, or the
    /// `replay.csv` of one).
    pub fn of_rows(job: &Job, columns: &[String], rows: &[Vec<f64>]) -> Result<Stage, StageError> {
        if rows.is_empty() {
            return Err(StageError::Empty);
        }
        let column = |name: &str| {
            columns
                .iter()
                .position(|c| c == name)
                .ok_or_else(|| StageError::Column(name.to_string()))
        };
        match job.scene() {
            Scene::CartPole(cp) => cart_pole(cp, rows, &column),
            Scene::Robot(r) => {
                let model = &r.robot;
                robot(model, rows, &column)
            }
            Scene::Channels(_) => Err(StageError::Nothing(job.scene().kind())),
        }
    }

    /// How far from the focus the scene reaches at the start (m): what the camera must hold.
    pub fn extent(&self) -> f64 {
        let first = &self.frames[0];
        let reach = self
            .parts
            .iter()
            .zip(&first.poses)
            .map(|(part, pose)| {
                let d: f64 = (0..3)
                    .map(|i| (pose.position[i] - first.focus[i]).powi(2))
                    .sum();
                d.sqrt() + part.solid.reach()
            })
            .fold(0.0, f64::max);
        reach.clamp(0.3, 10.0)
    }
}

type Column<'a> = dyn Fn(&str) -> Result<usize, StageError> + 'a;

/// Cart-pole: a rail between ±x_max with end posts, the cart, the pole on its top (the
/// simulator's y up is drawn as z up; θ leans the pole towards +x).
fn cart_pole(cp: &CartPole, rows: &[Vec<f64>], column: &Column) -> Result<Stage, StageError> {
    let (x, theta) = (column("x")?, column("theta")?);
    let (cart, l) = ([0.25, 0.15, 0.125], cp.pole_half_length);
    let rail = 0.02;
    let parts = vec![
        part("rail", Solid::Cuboid([cp.x_max, 0.03, rail]), GREY),
        part("left end", Solid::Cuboid([0.02, 0.06, 0.15]), GREY),
        part("right end", Solid::Cuboid([0.02, 0.06, 0.15]), GREY),
        part("cart", Solid::Cuboid(cart), PALETTE[0]),
        part(
            "pole",
            Solid::Capsule {
                radius: 0.03,
                half_length: l,
            },
            PALETTE[1],
        ),
    ];
    let frames = rows
        .iter()
        .map(|row| {
            let (x, th) = (row[x], row[theta]);
            let top = 2.0 * rail + 2.0 * cart[2];
            let pole = Pose {
                position: [x + l * th.sin(), 0.0, top + l * th.cos()],
                rotation: rpy([0.0, th, 0.0]),
            };
            Frame {
                time: row[0],
                poses: vec![
                    Pose::at([0.0, 0.0, rail]),
                    Pose::at([-cp.x_max - 0.02, 0.0, 0.15]),
                    Pose::at([cp.x_max + 0.02, 0.0, 0.15]),
                    Pose::at([x, 0.0, 2.0 * rail + cart[2]]),
                    pole,
                ],
                focus: [x, 0.0, top],
            }
        })
        .collect();
    Ok(Stage {
        parts,
        ground: Some(0.0),
        frames,
    })
}

fn part(name: &str, solid: Solid, color: [u8; 3]) -> Part {
    Part {
        name: name.to_string(),
        solid,
        color,
        alpha: 255,
    }
}

/// The obstacles and targets of `model`, appended to `parts`: their poses, which never change.
fn surroundings(model: &Robot, parts: &mut Vec<Part>) -> Vec<Pose> {
    let mut fixed = Vec::new();
    for o in &model.obstacles {
        parts.push(part(
            &o.name,
            Solid::Cuboid(o.size.map(|s| s / 2.0)),
            [175, 165, 150],
        ));
        fixed.push(Pose {
            position: o.position,
            rotation: rpy(o.rotation),
        });
    }
    for t in &model.targets {
        parts.push(Part {
            alpha: 150,
            ..part(&t.name, Solid::Ball(t.radius.max(0.02)), TARGET)
        });
        fixed.push(Pose::at(t.position));
    }
    fixed
}

/// A robot: its bodies where the sensors put them, its obstacles and targets where they stand.
fn robot(model: &Robot, rows: &[Vec<f64>], column: &Column) -> Result<Stage, StageError> {
    let mut parts = Vec::new();
    let mut columns = Vec::new();
    let free: Vec<&str> = model.free_bodies().collect();
    for (i, b) in model.bodies.iter().enumerate() {
        let r = b.radius.unwrap_or(0.0);
        let half_length = b.length.unwrap_or(0.0) / 2.0;
        let solid = match b.shape {
            Shape::Box => Solid::Cuboid(b.size.unwrap_or([0.0; 3]).map(|s| s / 2.0)),
            Shape::Sphere => Solid::Ball(r),
            Shape::Capsule => Solid::Capsule {
                radius: r,
                half_length,
            },
            Shape::Cylinder => Solid::Cylinder {
                radius: r,
                half_length,
            },
        };
        let color = if b.fixed {
            GREY
        } else if free.contains(&b.name.as_str()) {
            [235, 170, 30]
        } else {
            PALETTE[i % PALETTE.len()]
        };
        parts.push(Part {
            alpha: if b.collides { 255 } else { 110 },
            ..part(&b.name, solid, color)
        });
        let c = |q: &str| column(&format!("{}.{q}", b.name));
        columns.push([
            c("x")?,
            c("y")?,
            c("z")?,
            c("roll")?,
            c("pitch")?,
            c("yaw")?,
        ]);
    }
    let fixed = surroundings(model, &mut parts);
    let com = [column("com.x")?, column("com.y")?, column("com.z")?];
    let frames = rows
        .iter()
        .map(|row| {
            let mut poses: Vec<Pose> = columns
                .iter()
                .map(|c| Pose {
                    position: [row[c[0]], row[c[1]], row[c[2]]],
                    rotation: rpy([row[c[3]], row[c[4]], row[c[5]]]),
                })
                .collect();
            poses.extend(&fixed);
            Frame {
                time: row[0],
                poses,
                focus: com.map(|c| row[c]),
            }
        })
        .collect();
    Ok(Stage {
        parts,
        ground: model.ground.enabled.then_some(model.ground.height),
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rotation matrix agrees with turning about x, then y, then z.
    #[test]
    fn rpy_turns_about_world_axes_in_order() {
        let yaw = Pose {
            position: [0.0; 3],
            rotation: rpy([0.0, 0.0, std::f64::consts::FRAC_PI_2]),
        };
        let x = yaw.turn([1.0, 0.0, 0.0]);
        assert!((x[1] - 1.0).abs() < 1e-12 && x[0].abs() < 1e-12);
        let (r, p) = (0.3, -0.7);
        let m = rpy([r, p, 0.0]);
        let z = Pose {
            position: [0.0; 3],
            rotation: m,
        }
        .turn([0.0, 0.0, 1.0]);
        // Rx(r)·z = (0, -sin r, cos r); then Ry(p): x' = cos p·x + sin p·z.
        let expect = [p.sin() * r.cos(), -r.sin(), p.cos() * r.cos()];
        for i in 0..3 {
            assert!((z[i] - expect[i]).abs() < 1e-12, "{z:?} vs {expect:?}");
        }
    }
}
