//! What the simulator simulates: the object, where it starts, and the kinematic things around it
//! (ground, spheres, plates, gripped nodes), and one constructor per built-in scenario
//! ([`Scene::drop`], [`Scene::smash`], [`Scene::tear`], [`Scene::bend`], [`Scene::squash`]).

use super::SimError;
use crate::mesh::tet::RestFaces;
use crate::mesh::vec3::{add, bounding_box, norm, scale, sub, triangle_normal2, Vec3};

/// The object of a scenario, in its own units.
#[derive(Debug, Clone)]
pub struct Body {
    /// #N × 3 rest positions, in the mesh's units.
    pub rest: Vec<Vec3>,
    /// #M × 4 tets, positively oriented at rest.
    pub tets: Vec<[u32; 4]>,
    /// #M fraction of each tet inside the surface.
    pub inside_fraction: Vec<f64>,
    /// #K strength multiplier per interior face (the order of [`Scene::face_strength`]), or
    /// `None` for uniform strength.
    pub face_strength: Option<Vec<f64>>,
    /// Metres per mesh unit: the scene is the body scaled by this (1: the mesh is in metres).
    pub meters_per_unit: f64,
}

/// A kinematic, frictionless sphere moving at constant velocity (a projectile).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre at time 0.
    pub center: Vec3,
    /// Velocity, m/s.
    pub velocity: Vec3,
    /// Radius.
    pub radius: f64,
    /// Time after which the sphere is gone (`INFINITY`: never), seconds. A projectile that
    /// vanishes once it has passed through lets the pieces it hit fly on their own.
    pub release: f64,
}

/// A kinematic plate (a half-space boundary) moving at constant velocity. Nodes stay on the
/// side `normal` points to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plate {
    /// A point of the plane at time 0.
    pub point: Vec3,
    /// Unit normal, pointing into the free side.
    pub normal: Vec3,
    /// Velocity, m/s.
    pub velocity: Vec3,
    /// Time after which the plate is gone (`INFINITY`: never), seconds.
    pub release: f64,
}

/// Nodes whose motion is prescribed: they move rigidly from their start positions at constant
/// velocity (zero: pinned). Copies made by fracture stay in the group.
#[derive(Debug, Clone, PartialEq)]
pub struct Prescribed {
    /// Node ids.
    pub nodes: Vec<u32>,
    /// Velocity, m/s.
    pub velocity: Vec3,
}

/// What to simulate. Shapes: `N` nodes, `M` tets, `K` interior faces.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// #N × 3 rest (material-space) positions.
    pub rest: Vec<Vec3>,
    /// #M × 4 tets, positively oriented at rest, no node repeated.
    pub tets: Vec<[u32; 4]>,
    /// #M fraction of each tet inside the surface (mass and stiffness weight; floored at
    /// [`super::solver::MIN_WEIGHT`] so the lattice overhang stays simulable).
    pub inside_fraction: Vec<f64>,
    /// #N × 3 world positions at time 0.
    pub positions: Vec<Vec3>,
    /// #N × 3 velocities at time 0.
    pub velocities: Vec<Vec3>,
    /// Gravity, m/s².
    pub gravity: Vec3,
    /// Height `y` of a ground plane with normal +y, or `None`.
    pub ground: Option<f64>,
    /// Kinematic spheres.
    pub spheres: Vec<Sphere>,
    /// Kinematic plates.
    pub plates: Vec<Plate>,
    /// Node groups with prescribed motion.
    pub prescribed: Vec<Prescribed>,
    /// #K strength multiplier per interior face, in the order of
    /// `RestFaces::build(tets, 0..N).interior`, or `None` for uniform strength.
    pub face_strength: Option<Vec<f64>>,
}

/// Gravity of every scenario, m/s² (y is up).
pub const GRAVITY: Vec3 = [0.0, -9.81, 0.0];

impl Scene {
    /// The body in metres, standing on the ground `y = 0`, centred over the origin in x and z,
    /// at rest under [`GRAVITY`], with nothing else in the scene.
    pub fn standing(body: Body) -> Scene {
        let rest: Vec<Vec3> = body
            .rest
            .iter()
            .map(|&p| scale(p, body.meters_per_unit))
            .collect();
        let (lo, hi) = bounding_box(&rest).unwrap_or_default();
        let offset = [0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])];
        let positions: Vec<Vec3> = rest.iter().map(|&p| sub(p, offset)).collect();
        Scene {
            velocities: vec![[0.0; 3]; rest.len()],
            positions,
            rest,
            tets: body.tets,
            inside_fraction: body.inside_fraction,
            gravity: GRAVITY,
            ground: Some(0.0),
            spheres: Vec::new(),
            plates: Vec::new(),
            prescribed: Vec::new(),
            face_strength: body.face_strength,
        }
    }

    /// Drop: the body tilted by `tilt` degrees about z (about its centroid), its lowest point
    /// `height` metres above the ground, its centroid over the origin in x and z.
    pub fn drop(body: Body, height: f64, tilt: f64) -> Scene {
        let mut scene = Scene::standing(body);
        let x = &mut scene.positions;
        let mean = column_mean(x);
        let a = tilt.to_radians();
        let (c, s) = (a.cos(), a.sin());
        for p in x.iter_mut() {
            let d = sub(*p, mean);
            *p = [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]];
        }
        let lift = height - x.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let centre = column_mean(x);
        for p in x.iter_mut() {
            *p = [p[0] - centre[0], p[1] + lift, p[2] - centre[2]];
        }
        scene
    }

    /// Smash: a frictionless sphere of `radius` (default 0.3 × the body's diagonal) flies along
    /// −x at `speed` m/s and reaches the body standing on the ground at `impact_time` seconds,
    /// level with its middle; it vanishes once it has passed through, so the pieces fly on.
    pub fn smash(body: Body, speed: f64, radius: Option<f64>, impact_time: f64) -> Scene {
        let mut scene = Scene::standing(body);
        let (lo, hi) = bounding_box(&scene.positions).unwrap_or_default();
        let radius = radius.unwrap_or_else(|| 0.3 * diagonal(&scene.rest));
        let start = hi[0] + radius + speed * impact_time;
        let through = (hi[0] - lo[0] + 2.0 * radius) / speed;
        scene.spheres = vec![Sphere {
            center: [start, 0.5 * (lo[1] + hi[1]), 0.0],
            velocity: [-speed, 0.0, 0.0],
            radius,
            release: impact_time + through,
        }];
        scene
    }

    /// Tear: the body held in the air by both ends (a `grip` fraction of its length along its
    /// longer horizontal axis each), pulled apart at `pull_speed` m/s each.
    pub fn tear(body: Body, pull_speed: f64, grip: f64) -> Result<Scene, SimError> {
        let mut scene = Scene::standing(body);
        let (axis, first, last) = grip_ends(&scene.positions, grip)?;
        let lift = 0.5 * diagonal(&scene.rest);
        let (mut v_first, mut v_last) = ([0.0; 3], [0.0; 3]);
        (v_first[axis], v_last[axis]) = (-pull_speed, pull_speed);
        scene.hold(lift, first, v_first, last, v_last);
        Ok(scene)
    }

    /// Bend: one end of the body held (a `grip` fraction of its length), the other pushed down
    /// at `push_speed` m/s, high enough that the pushed end stays above the ground for
    /// `duration` seconds. Wood's fibres run along the held axis: a face along them is `grain`
    /// times weaker than one across them (in between by the squared cosine of its normal with
    /// the axis), so a crack that starts across the branch splinters along its fibres.
    pub fn bend(
        body: Body,
        push_speed: f64,
        grip: f64,
        grain: f64,
        duration: f64,
    ) -> Result<Scene, SimError> {
        let n = body.rest.len();
        if let Some(t) = body
            .tets
            .iter()
            .position(|t| t.iter().any(|&v| v as usize >= n))
        {
            return Err(SimError::BadTet {
                tet: t,
                why: "refers to a node that does not exist",
            });
        }
        // Face normals in the mesh's own units: their direction does not depend on the scale.
        let identity: Vec<u32> = (0..n as u32).collect();
        let normals: Vec<Vec3> = RestFaces::build(&body.tets, &identity)
            .interior
            .iter()
            .map(|[a, _]| {
                let p = a.nodes(&body.tets).map(|v| body.rest[v as usize]);
                let normal = triangle_normal2(p[0], p[1], p[2]);
                let length = norm(normal).max(1e-300);
                normal.map(|c| c / length)
            })
            .collect();
        let mut scene = Scene::standing(body);
        let (axis, first, last) = grip_ends(&scene.positions, grip)?;
        if !(grain.is_finite() && grain >= 1.0) {
            return Err(SimError::BadParameter {
                name: "grain",
                value: grain,
                why: "must be at least 1 (1: the same strength in every direction)",
            });
        }
        let weak = 1.0 / grain;
        let along = normals
            .iter()
            .map(|u| weak + (1.0 - weak) * (u[axis] * u[axis]));
        scene.face_strength = Some(match scene.face_strength.take() {
            None => along.collect(),
            Some(s) if s.len() == normals.len() => along.zip(s).map(|(g, s)| s * g).collect(),
            Some(s) => {
                return Err(SimError::Length {
                    name: "face_strength",
                    actual: s.len(),
                    expected: normals.len(),
                })
            }
        });
        let size = diagonal(&scene.rest);
        let low = last
            .iter()
            .map(|&v| scene.positions[v as usize][1])
            .fold(f64::INFINITY, f64::min);
        let lift = 0.5 * size;
        let needed = push_speed * duration + 0.05 * size - low;
        let lift = if needed > lift { needed } else { lift };
        scene.hold(lift, first, [0.0; 3], last, [0.0, -push_speed, 0.0]);
        Ok(scene)
    }

    /// Squash: a plate on top of the body standing on the ground presses down at
    /// `squash_speed` m/s (default: by `squash` × the body's height by `release`) and is gone
    /// at `release` seconds (default 0.7 × `duration`).
    pub fn squash(
        body: Body,
        squash_speed: Option<f64>,
        squash: f64,
        release: Option<f64>,
        duration: f64,
    ) -> Scene {
        let mut scene = Scene::standing(body);
        let (lo, hi) = bounding_box(&scene.positions).unwrap_or_default();
        let release = release.unwrap_or(0.7 * duration);
        let speed = squash_speed.unwrap_or(squash * (hi[1] - lo[1]) / release);
        scene.plates = vec![Plate {
            point: [0.0, hi[1], 0.0],
            normal: [0.0, -1.0, 0.0],
            velocity: [0.0, -speed, 0.0],
            release,
        }];
        scene
    }

    /// Lift the body by `lift` and grip two node groups, moving at constant velocities.
    fn hold(&mut self, lift: f64, first: Vec<u32>, v_first: Vec3, last: Vec<u32>, v_last: Vec3) {
        for p in &mut self.positions {
            p[1] += lift;
        }
        self.prescribed = vec![
            Prescribed {
                nodes: first,
                velocity: v_first,
            },
            Prescribed {
                nodes: last,
                velocity: v_last,
            },
        ];
    }
}

/// The longer horizontal axis of `positions` (x on a tie, else z) and the nodes within `grip`
/// × the length of its low and its high end.
fn grip_ends(positions: &[Vec3], grip: f64) -> Result<(usize, Vec<u32>, Vec<u32>), SimError> {
    let (lo, hi) = bounding_box(positions).unwrap_or_default();
    let axis = if hi[0] - lo[0] >= hi[2] - lo[2] { 0 } else { 2 };
    let (lo, hi) = (lo[axis], hi[axis]);
    if !(grip > 0.0 && grip < 0.5) {
        return Err(SimError::BadParameter {
            name: "grip",
            value: grip,
            why: "must be between 0 and 0.5 (a fraction of the length)",
        });
    }
    let ends = |keep: &dyn Fn(f64) -> bool| {
        (0..positions.len() as u32)
            .filter(|&v| keep(positions[v as usize][axis]))
            .collect()
    };
    let first = ends(&|x| x <= lo + grip * (hi - lo));
    let last = ends(&|x| x >= hi - grip * (hi - lo));
    Ok((axis, first, last))
}

/// The length of the bounding box's diagonal.
fn diagonal(points: &[Vec3]) -> f64 {
    let (lo, hi) = bounding_box(points).unwrap_or_default();
    norm(sub(hi, lo))
}

/// The mean of each coordinate.
fn column_mean(points: &[Vec3]) -> Vec3 {
    let sum = points.iter().fold([0.0; 3], |s, &p| add(s, p));
    sum.map(|s| s / points.len() as f64)
}
