//! What the simulator simulates: the object, where it starts, and the kinematic things around it
//! (ground, spheres, plates, gripped nodes).

use crate::mesh::vec3::Vec3;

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
