//! The XPBD fracture solver.
//!
//! Each frame is split into `substeps` small steps (Macklin et al. 2019, "Small steps in
//! physics simulation"). A substep predicts positions under gravity, projects every tet's two
//! corotated constraints (deviatoric `C_D = ‖F − R‖` with compliance `1/(2μ)`, `R` the rotation
//! of `F` by the robust quaternion iteration of Müller et al. 2016; volume `C_H = det F − 1`
//! with compliance `1/λ`, which also pulls inverted tets back; both with stiffness-proportional
//! XPBD damping), resolves contact with the ground, spheres and plates (with Coulomb friction
//! on the positional correction), pushes any elastic tet squeezed below [`MIN_VOLUME`] back to
//! it, resolves contact between separated pieces and puts back on the ground what that pushed
//! into it, derives velocities, flows plastically (bounded by `max_stretch`), and finally
//! separates faces (see below).
//!
//! Why corotated rather than the stable Neo-Hookean constraints of Macklin & Müller (2021):
//! their deviatoric constraint `√tr(FᵀF)` is not zero at rest and only balances the volume
//! term once the iteration converges; with the one or two Gauss–Seidel iterations per substep
//! that make XPBD fast, a stiff tet at rest is squeezed every substep, which shows as spurious
//! stress (and fracture) at rest. Both corotated constraints vanish at rest, so an unloaded
//! body is in equilibrium whatever the iteration count.
//!
//! Fracture ([`super::fracture`]): faces compare the nonlocal stress (rotated back to the rest
//! frame and averaged over about two elements) and their tets' stretch along the face's rest
//! normal with their strength and the material's `crack_stretch`; cracks start at few faces and
//! grow along their fronts, at most `max_separations` faces per substep, the most overloaded
//! first, and never so as to cut off less than `min_piece` of the volume. Separated faces
//! duplicate nodes through [`duplicate_nodes`]; the copies start with their twin's position and
//! velocity, so momentum and energy are unchanged by the split. Separated pieces collide with
//! each other ([`super::contact`]). No node may move faster than 1.5 × the fastest thing in the
//! scene + 1 m/s (a tet crushed flat can pop back in one substep; the cap keeps that energy from
//! throwing pieces away).
//!
//! Determinism: the constraint projection is a serial Gauss–Seidel sweep in tet order; only
//! the per-tet stress is computed in parallel (an order-preserving map). The strength jitter is
//! a hash of `(seed, face)`, not a stream, so it does not depend on evaluation order.

// Index loops over 3 × 3 matrices and parallel arrays read as the math they implement.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use super::contact::Contact;
use super::fracture::Fracture;
use super::heal::heal_slits;
use super::lattice::tet_components;
use super::settle::Settling;
use super::{Material, Scene, SimError};
use crate::lowres::LowresAnimation;
use crate::mesh::tet::{duplicate_nodes, signed_volume, RestFaces};
use crate::mesh::vec3::{add, cross, distance, dot, norm, scale, sub, Vec3};

/// A 3 × 3 matrix, row-major: `m[row][col]`.
pub(crate) type M3 = [[f64; 3]; 3];

/// Time stepping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Seconds simulated (default 2).
    pub duration: f64,
    /// Output frames per second (default 30); frame 0 is time 0.
    pub fps: f64,
    /// Substeps per frame (default 40).
    pub substeps: usize,
    /// Constraint iterations per substep (default 1).
    pub iterations: usize,
    /// Seed of the strength jitter (default 0).
    pub seed: u64,
    /// Most faces separated per substep; 0 picks `max(8, K / 400)` (default 0).
    pub max_separations: usize,
    /// Smallest piece that may break off, as a fraction of the object's volume (default
    /// 0.01; never fewer than [`super::fracture::MIN_PIECE_TETS`] tets).
    pub min_piece: f64,
    /// Slits (separated faces with one piece on both sides) that never open by more than this
    /// fraction of the mean rest edge are closed again after the simulation (default 0.25;
    /// 0 keeps every slit). See [`super::heal`].
    pub heal_slits: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            duration: 2.0,
            fps: 30.0,
            substeps: 40,
            iterations: 1,
            seed: 0,
            max_separations: 0,
            min_piece: 0.01,
            heal_slits: 0.25,
        }
    }
}

/// The result of [`simulate`].
#[derive(Debug, Clone)]
pub struct SimOutcome {
    /// The animation (valid: passes [`LowresAnimation::validate`]).
    pub animation: LowresAnimation,
    /// Pieces at the end (connected components through unseparated faces).
    pub pieces: usize,
    /// Faces flagged as separated (those that opened and slits that did not yet split a node).
    pub flagged_faces: usize,
    /// Faces whose tets no longer share their nodes (`crack_tets` rows).
    pub separated_faces: usize,
    /// Slit faces closed again because they never opened ([`SimOptions::heal_slits`]).
    pub healed_faces: usize,
    /// Substeps taken.
    pub substeps: usize,
    /// Deepest penetration between pieces that contact resolved (before resolving), in scene
    /// units.
    pub deepest_contact: f64,
    /// Deepest intrusion that settling the kept frames pushed out ([`super::settle`]), in
    /// scene units.
    pub settled_contact: f64,
}

/// The six edges of a tet, as corner pairs.
const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Substeps between plastic flow updates.
const PLASTIC_EVERY: usize = 4;

/// Smallest volume an elastic tet keeps, as a fraction of its rest volume (det F), after the
/// ground (see `State::keep_volume`): the rig maps the render mesh through every tet, and a
/// flat or inverted one maps it inside out. Not for plastic materials (clay): their flow keeps the volume, and a hard limit
/// between a plate and the ground fought the flow and stretched edges past `max_stretch`.
pub const MIN_VOLUME: f64 = 0.3;

/// The volume limit moves a node by at most this fraction of its tet's mean rest edge per
/// call (see [`keep_volume`]).
const VOLUME_STEP: f64 = 0.5;

/// Smallest mass and stiffness weight of a tet, however little of it lies inside the surface.
pub const MIN_WEIGHT: f64 = 0.05;

/// The edge matrix `[p1 − p0, p2 − p0, p3 − p0]` (edges as columns) of a tet's corners `p`.
fn edge_matrix(p: [Vec3; 4]) -> M3 {
    let (e1, e2, e3) = (sub(p[1], p[0]), sub(p[2], p[0]), sub(p[3], p[0]));
    [
        [e1[0], e2[0], e3[0]],
        [e1[1], e2[1], e3[1]],
        [e1[2], e2[2], e3[2]],
    ]
}

/// `∂C/∂x_i` of a tet's four nodes for a constraint with `∂C/∂F = g` and `F = Ds B`: the
/// columns of `g Bᵀ` for nodes 1..3, minus their sum for node 0.
fn node_gradients(g: &M3, b: &M3) -> [Vec3; 4] {
    let gb = mat_mul(g, &transpose(b));
    let (g1, g2, g3) = (col(&gb, 0), col(&gb, 1), col(&gb, 2));
    [scale(add(add(g1, g2), g3), -1.0), g1, g2, g3]
}

/// The mean of a tet's six rest edge lengths.
fn mean_edge(rest_edges: &[f64; 6]) -> f64 {
    rest_edges.iter().sum::<f64>() / 6.0
}

fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

fn transpose(a: &M3) -> M3 {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

fn det(a: &M3) -> f64 {
    a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
}

fn inverse(a: &M3) -> Option<M3> {
    let d = det(a);
    if !(d.abs() > 0.0) {
        return None;
    }
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            // Cofactor of (j, i), cyclic form (sign included).
            c[i][j] = (a[j1][i1] * a[j2][i2] - a[j1][i2] * a[j2][i1]) / d;
        }
    }
    Some(c)
}

/// Columns of `F` as vectors.
fn col(a: &M3, j: usize) -> Vec3 {
    [a[0][j], a[1][j], a[2][j]]
}

/// Cofactor matrix `∂ det F / ∂F`, columns `f1 × f2, f2 × f0, f0 × f1`.
fn cofactor(f: &M3) -> M3 {
    let (f0, f1, f2) = (col(f, 0), col(f, 1), col(f, 2));
    let c = [cross(f1, f2), cross(f2, f0), cross(f0, f1)];
    [
        [c[0][0], c[1][0], c[2][0]],
        [c[0][1], c[1][1], c[2][1]],
        [c[0][2], c[1][2], c[2][2]],
    ]
}

/// Eigen-decomposition of a symmetric 3 × 3 matrix by cyclic Jacobi sweeps: eigenvalues and
/// the eigenvectors as the columns of the returned matrix.
fn sym_eigen(mut a: M3) -> ([f64; 3], M3) {
    let mut v: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..12 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if !(off > 1e-30 * diag) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // a ← Jᵀ a J with the rotation J in the (p, q) plane.
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vkp, vkq) = (row[p], row[q]);
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

/// SplitMix64: the per-face jitter is a hash of (seed, face), independent of evaluation order.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit_hash(seed: u64, i: u64) -> f64 {
    (splitmix(splitmix(seed) ^ i) >> 11) as f64 / (1u64 << 53) as f64
}

/// Simulation state. Node arrays grow when fracture duplicates nodes.
struct State {
    x: Vec<Vec3>,
    x_prev: Vec<Vec3>,
    v: Vec<Vec3>,
    inv_mass: Vec<f64>,
    /// Prescribed group of each node (`u32::MAX`: free) and its position at time 0.
    group: Vec<u32>,
    anchor: Vec<Vec3>,
    /// Rest vertex (the original node) of each node.
    rest_vertex: Vec<u32>,
    /// The node each copy was split from (itself for original nodes).
    parent: Vec<u32>,
    tets: Vec<[u32; 4]>,
    /// Per tet: `Dm⁻¹ Fp⁻¹` (rest shape inverse times inverse plastic deformation).
    b: Vec<M3>,
    /// Per tet: `Dm⁻¹` of the original rest shape, and its six rest edge lengths.
    b0: Vec<M3>,
    rest_edges: Vec<[f64; 6]>,
    /// Per tet: `ρ V w` (mass) and `V w` (stiffness weight).
    tet_mass: Vec<f64>,
    tet_weight: Vec<f64>,
    /// Per tet: the rotation of its deformation, as a unit quaternion (warm start).
    q: Vec<[f64; 4]>,
}

impl State {
    /// The state at time 0: the scene's positions and velocities, each tet's rest shape, mass
    /// and stiffness weight, and its rotation converged on the initial pose.
    fn start(scene: &Scene, material: &Material) -> State {
        let m = scene.tets.len();
        let mut b = Vec::with_capacity(m);
        let mut tet_mass = Vec::with_capacity(m);
        let mut tet_weight = Vec::with_capacity(m);
        let mut rest_edges = Vec::with_capacity(m);
        for (t, tet) in scene.tets.iter().enumerate() {
            let p = tet.map(|v| scene.rest[v as usize]);
            rest_edges.push(EDGES.map(|(a, c)| distance(p[a], p[c])));
            b.push(inverse(&edge_matrix(p)).expect("checked non-degenerate"));
            let w = signed_volume(p[0], p[1], p[2], p[3])
                * scene.inside_fraction[t].clamp(MIN_WEIGHT, 1.0);
            tet_weight.push(w);
            tet_mass.push(material.density * w);
        }
        let identity: Vec<u32> = (0..scene.rest.len() as u32).collect();
        let mut group = vec![u32::MAX; identity.len()];
        for (gi, grp) in scene.prescribed.iter().enumerate() {
            for &v in &grp.nodes {
                group[v as usize] = gi as u32;
            }
        }
        let mut st = State {
            x: scene.positions.clone(),
            x_prev: scene.positions.clone(),
            v: scene.velocities.clone(),
            inv_mass: vec![],
            group,
            anchor: scene.positions.clone(),
            rest_vertex: identity.clone(),
            parent: identity,
            tets: scene.tets.clone(),
            b0: b.clone(),
            rest_edges,
            b,
            tet_mass,
            tet_weight,
            q: vec![[1.0, 0.0, 0.0, 0.0]; m],
        };
        // Start every tet's rotation converged on its initial pose, so a rotated start is no
        // strain.
        for t in 0..m {
            let f = st.deformation(t);
            rotation(&f, &mut st.q[t], 30);
        }
        st.update_masses();
        st
    }

    fn update_masses(&mut self) {
        let group = &self.group;
        self.inv_mass = inverse_masses(&self.tets, &self.tet_mass, self.x.len(), |n| {
            group[n] != u32::MAX
        });
    }

    fn deformation(&self, t: usize) -> M3 {
        mat_mul(&self.shape(t), &self.b[t])
    }

    /// The deformed edge matrix `Ds` of tet `t`.
    fn shape(&self, t: usize) -> M3 {
        edge_matrix(self.tets[t].map(|n| self.x[n as usize]))
    }

    /// One XPBD update of the constraint with value `c` and `∂C/∂F = g` on tet `t`.
    fn project(&mut self, t: usize, c: f64, g: &M3, compliance: f64, damping: f64, dt: f64) {
        let tet = self.tets[t];
        let grads = node_gradients(g, &self.b[t]);
        let mut wsum = 0.0;
        let mut rate = 0.0;
        for k in 0..4 {
            let n = tet[k] as usize;
            wsum += self.inv_mass[n] * dot(grads[k], grads[k]);
            rate += dot(grads[k], sub(self.x[n], self.x_prev[n]));
        }
        if !(wsum > 1e-30) {
            return;
        }
        let alpha = compliance / (dt * dt);
        let gamma = damping / dt;
        let dlambda = (-c - gamma * rate) / ((1.0 + gamma) * wsum + alpha);
        if !dlambda.is_finite() {
            return;
        }
        for k in 0..4 {
            let n = tet[k] as usize;
            let w = self.inv_mass[n];
            if w > 0.0 {
                self.x[n] = add(self.x[n], scale(grads[k], w * dlambda));
            }
        }
    }
}

impl State {
    /// A tet squeezed below `j_min` of its (plastic) rest volume, or inverted, is pushed back
    /// to `j_min` (within a bounded move per call, see [`keep_volume`]): a hard constraint on
    /// det F, after the ground has pushed its nodes up and before contact between pieces
    /// (which can still squeeze a tet again; run last instead, it fought the ground and left
    /// nodes 12 % of the object's size below it on the bunny smash). Nodes resting on the
    /// ground stay where they are, so a landing cannot flatten a tet against the ground (it
    /// did: 47 tets of the dropped pot had zero volume on impact); a tet lying with all four
    /// nodes on the ground is left as it is.
    fn keep_volume(&mut self, t: usize, j_min: f64, ground: Option<f64>) {
        keep_volume(
            &mut self.x,
            &self.inv_mass,
            self.tets[t],
            &self.b[t],
            mean_edge(&self.rest_edges[t]),
            j_min,
            ground,
        );
    }
}

/// [`State::keep_volume`] on positions `x` with inverse masses `inv_mass`, for the tet `tet`
/// with `B = Dm⁻¹` (of its rest shape) and mean rest edge `mean_edge`: the volume limit of the
/// simulation, and of settling ([`super::settle`]).
pub(crate) fn keep_volume(
    x: &mut [Vec3],
    inv_mass: &[f64],
    tet: [u32; 4],
    b: &M3,
    mean_edge: f64,
    j_min: f64,
    ground: Option<f64>,
) {
    let f = mat_mul(&edge_matrix(tet.map(|n| x[n as usize])), b);
    let j = det(&f);
    if !(j < j_min) {
        return;
    }
    // Nodes resting on the ground are held.
    let w = tet.map(|n| {
        let n = n as usize;
        if ground.is_some_and(|y| x[n][1] <= y) {
            0.0
        } else {
            inv_mass[n]
        }
    });
    // Hard, and bounded: det F is cubic in the positions, and one linearised step from a
    // crushed tet, where its gradient is small, can throw a node several edges (measured on a
    // dropped penguin: 0.42 units, two edges, in one call, which stretched the 32-tet piece
    // breaking off there 5.7 × for a frame; a smashed boot, 33 ×). So the step is shortened
    // to move no node more than VOLUME_STEP × the mean rest edge; a tet that needs more is
    // pushed on in the next iteration. (Steps of a quarter edge re-linearised up to 8 or 32
    // times, or of a whole edge, left more inverted tets or larger stretches over ten drops
    // and smashes of real meshes.)
    let cap = VOLUME_STEP * mean_edge;
    let grads = node_gradients(&cofactor(&f), b);
    let wsum: f64 = (0..4).map(|k| w[k] * dot(grads[k], grads[k])).sum();
    if !(wsum > 1e-30) {
        return;
    }
    let mut dlambda = (j_min - j) / wsum;
    let longest = (0..4)
        .map(|k| w[k] * norm(grads[k]) * dlambda)
        .fold(0.0, f64::max);
    if longest > cap {
        dlambda *= cap / longest;
    }
    if !dlambda.is_finite() {
        return;
    }
    for k in 0..4 {
        if w[k] > 0.0 {
            let n = tet[k] as usize;
            x[n] = add(x[n], scale(grads[k], w[k] * dlambda));
        }
    }
}

/// The rotation closest to `a` (the polar rotation where it is defined), by the iteration of
/// Müller, Bender, Chentanez, Macklin (2016), warm-started from and written back to `q`
/// (a unit quaternion `[w, x, y, z]`). Always a proper rotation, even for flat or inverted `a`.
fn rotation(a: &M3, q: &mut [f64; 4], iterations: usize) -> M3 {
    let mut r = quat_matrix(q);
    for _ in 0..iterations {
        let mut omega = [0.0; 3];
        let mut d = 0.0;
        for j in 0..3 {
            let (rj, aj) = (col(&r, j), col(a, j));
            omega = add(omega, cross(rj, aj));
            d += dot(rj, aj);
        }
        let omega = scale(omega, 1.0 / (d.abs() + 1e-9));
        let w = norm(omega);
        if w < 1e-9 {
            break;
        }
        let axis = scale(omega, 1.0 / w);
        let (s, c) = (0.5 * w).sin_cos();
        let p = [c, axis[0] * s, axis[1] * s, axis[2] * s];
        let n = [
            p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
            p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
            p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
            p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
        ];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] + n[3] * n[3]).sqrt();
        *q = n.map(|x| x / l);
        r = quat_matrix(q);
    }
    r
}

fn quat_matrix(q: &[f64; 4]) -> M3 {
    let [w, x, y, z] = *q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Cauchy stress of the corotated energy `μ ‖F − R‖² + λ/2 (J − 1)²`.
fn cauchy(f: &M3, r: &M3, mu: f64, lambda: f64) -> M3 {
    let j = det(f);
    let cof = cofactor(f);
    let mut p = [[0.0; 3]; 3];
    for i in 0..3 {
        for c in 0..3 {
            p[i][c] = 2.0 * mu * (f[i][c] - r[i][c]) + lambda * (j - 1.0) * cof[i][c];
        }
    }
    let s = mat_mul(&p, &transpose(f));
    let jc = j.max(0.1);
    s.map(|row| row.map(|x| x / jc))
}

fn check_scene(scene: &Scene, options: &SimOptions) -> Result<(), SimError> {
    let n = scene.rest.len();
    let m = scene.tets.len();
    let len = |name, actual, expected| {
        if actual != expected {
            Err(SimError::Length {
                name,
                actual,
                expected,
            })
        } else {
            Ok(())
        }
    };
    len("positions", scene.positions.len(), n)?;
    len("velocities", scene.velocities.len(), n)?;
    len("inside_fraction", scene.inside_fraction.len(), m)?;
    if m == 0 {
        return Err(SimError::TooFewTets { requested: 0 });
    }
    for (t, tet) in scene.tets.iter().enumerate() {
        if tet.iter().any(|&v| v as usize >= n) {
            return Err(SimError::BadTet {
                tet: t,
                why: "refers to a node that does not exist",
            });
        }
        let p = tet.map(|v| scene.rest[v as usize]);
        let vol = signed_volume(p[0], p[1], p[2], p[3]);
        let l = crate::mesh::tet::longest_edge(p);
        if !(vol > crate::mesh::tet::DEGENERATE * l * l * l / 6.0) {
            return Err(SimError::BadTet {
                tet: t,
                why: "is inverted or degenerate at rest; orient tets positively and drop flat ones",
            });
        }
    }
    for g in &scene.prescribed {
        if let Some(&bad) = g.nodes.iter().find(|&&v| v as usize >= n) {
            return Err(SimError::BadParameter {
                name: "prescribed node",
                value: bad as f64,
                why: "does not exist",
            });
        }
    }
    let positive = |name, value: f64| {
        if value > 0.0 && value.is_finite() {
            Ok(())
        } else {
            Err(SimError::BadParameter {
                name,
                value,
                why: "must be positive and finite",
            })
        }
    };
    positive("duration", options.duration)?;
    positive("fps", options.fps)?;
    positive("substeps", options.substeps as f64)?;
    positive("iterations", options.iterations as f64)?;
    if !(options.min_piece >= 0.0 && options.min_piece < 0.5) {
        return Err(SimError::BadParameter {
            name: "min_piece",
            value: options.min_piece,
            why: "must be a fraction of the volume in [0, 0.5)",
        });
    }
    if !(options.heal_slits >= 0.0 && options.heal_slits.is_finite()) {
        return Err(SimError::BadParameter {
            name: "heal_slits",
            value: options.heal_slits,
            why: "must be a fraction of the mean edge, 0 or more",
        });
    }
    if options.duration * options.fps > 100_000.0 {
        return Err(SimError::BadParameter {
            name: "duration × fps",
            value: options.duration * options.fps,
            why: "is more than 100000 frames",
        });
    }
    for s in &scene.spheres {
        positive("sphere radius", s.radius)?;
    }
    for p in &scene.plates {
        if !((norm(p.normal) - 1.0).abs() < 1e-6) {
            return Err(SimError::BadParameter {
                name: "plate normal length",
                value: norm(p.normal),
                why: "must be 1",
            });
        }
    }
    Ok(())
}

/// Simulate `scene` with `material`. `progress(frames_done, frames_total)` is called after each
/// frame; returning `false` stops with [`SimError::Interrupted`].
///
/// The returned animation has the fully duplicated node set: a copy made by fracture sits on
/// its twin in every frame before its split. `node_origin` maps each node to its rest node,
/// `crack_tets` lists the faces whose tets no longer share their nodes and `crack_times` the
/// substep time each was flagged.
pub fn simulate(
    scene: &Scene,
    material: &Material,
    options: &SimOptions,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<SimOutcome, SimError> {
    let mut run = Run::start(scene, material, options)?;
    let frames_total = (options.duration * options.fps).round() as usize;
    let mut frames: Vec<Vec<Vec3>> = Vec::with_capacity(frames_total + 1);
    frames.push(run.st.x.clone());
    for frame in 1..=frames_total {
        for _ in 0..options.substeps {
            if crate::cancel::is_requested() {
                return Err(SimError::Interrupted);
            }
            run.substep();
            run.fracture_step();
        }
        frames.push(run.st.x.clone());
        if !progress(frame, frames_total) {
            return Err(SimError::Interrupted);
        }
    }
    Ok(run.finish(frames))
}

/// One simulation in progress: the state, the fracture and contact bookkeeping, and the
/// constants derived from the scene, the material and the options.
struct Run<'a> {
    scene: &'a Scene,
    material: &'a Material,
    options: &'a SimOptions,
    st: State,
    /// The interior faces at rest, in `face_strength` order.
    faces: RestFaces,
    fracture: Fracture,
    contact: Contact,
    /// Lamé parameters.
    mu: f64,
    lambda: f64,
    /// Substep length, seconds.
    dt: f64,
    /// Fastest any node may move ([`speed_cap`]).
    speed_cap: f64,
    /// The material with its plastic rate compounded over [`PLASTIC_EVERY`] substeps, or
    /// `None` for an elastic one.
    plastic: Option<Material>,
    /// Whether any face can separate (finite strength).
    breakable: bool,
    /// Most faces separated per substep.
    max_separations: usize,
    /// Per interior face: the substep time it was flagged.
    flag_time: Vec<f64>,
    flagged_count: usize,
    /// Substeps taken.
    step: usize,
    deepest_contact: f64,
}

impl<'a> Run<'a> {
    /// Check the input and set up the state at time 0.
    fn start(
        scene: &'a Scene,
        material: &'a Material,
        options: &'a SimOptions,
    ) -> Result<Self, SimError> {
        material.check()?;
        check_scene(scene, options)?;
        let (mu, lambda) = material.lame();
        let identity: Vec<u32> = (0..scene.rest.len() as u32).collect();
        let faces = RestFaces::build(&scene.tets, &identity);
        if !faces.overfull.is_empty() {
            return Err(SimError::BadTet {
                tet: faces.overfull[0][0].tet as usize,
                why:
                    "shares a face with two or more other tets; the tet mesh must be a manifold volume",
            });
        }
        let k = faces.interior.len();
        if let Some(fs) = &scene.face_strength {
            if fs.len() != k {
                return Err(SimError::Length {
                    name: "face_strength",
                    actual: fs.len(),
                    expected: k,
                });
            }
            if let Some(&bad) = fs.iter().find(|&&s| !(s > 0.0)) {
                return Err(SimError::BadParameter {
                    name: "face_strength",
                    value: bad,
                    why: "must be positive everywhere",
                });
            }
        }
        let dt = 1.0 / (options.fps * options.substeps as f64);
        let speed_cap = speed_cap(scene, options, dt)?;
        let st = State::start(scene, material);
        let breakable = material.breakable();
        let (face_strength, stretch_limit) = face_limits(scene, material, options.seed, k);
        let max_separations = if options.max_separations == 0 {
            (k / 400).max(8)
        } else {
            options.max_separations
        };
        let fracture = Fracture::new(
            &scene.rest,
            &scene.tets,
            &faces,
            face_strength,
            stretch_limit,
            options.min_piece,
        );
        let max_rest_edge = st
            .rest_edges
            .iter()
            .flatten()
            .fold(0.0f64, |a, &b| a.max(b));
        let mut contact = Contact::new(max_rest_edge);
        contact.refresh(&st.tets, st.x.len());
        // Plastic flow runs every few substeps (it needs an eigen-decomposition per tet), at the
        // rate that compounds to the material's per-substep rate.
        let plastic = material.yield_strain.is_finite().then(|| Material {
            plastic_rate: 1.0 - (1.0 - material.plastic_rate).powi(PLASTIC_EVERY as i32),
            ..*material
        });
        Ok(Run {
            scene,
            material,
            options,
            st,
            faces,
            fracture,
            contact,
            mu,
            lambda,
            dt,
            speed_cap,
            plastic,
            breakable,
            max_separations,
            flag_time: vec![0.0; k],
            flagged_count: 0,
            step: 0,
            deepest_contact: 0.0,
        })
    }

    /// The time at the end of the current substep.
    fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// One substep of integration: predict under gravity and the prescribed motion, project
    /// the tets' constraints and resolve contact (Gauss–Seidel, `iterations` times), derive the
    /// velocities, and every [`PLASTIC_EVERY`] substeps flow plastically.
    fn substep(&mut self) {
        self.step += 1;
        let (t, dt) = (self.time(), self.dt);
        let st = &mut self.st;
        for i in 0..st.x.len() {
            st.x_prev[i] = st.x[i];
            if st.group[i] != u32::MAX {
                let vel = self.scene.prescribed[st.group[i] as usize].velocity;
                st.x[i] = add(st.anchor[i], scale(vel, t));
            } else if st.inv_mass[i] > 0.0 {
                st.v[i] = add(st.v[i], scale(self.scene.gravity, dt));
                st.x[i] = add(st.x[i], scale(st.v[i], dt));
            }
        }
        let friction = self.material.friction;
        for _ in 0..self.options.iterations {
            self.project_tets();
            collide(&mut self.st, self.scene, friction, t, dt);
            if self.plastic.is_none() {
                for t in 0..self.st.tets.len() {
                    self.st.keep_volume(t, MIN_VOLUME, self.scene.ground);
                }
            }
            if self.contact.active() {
                let st = &mut self.st;
                let d =
                    self.contact
                        .resolve(&mut st.x, &st.x_prev, &st.inv_mass, &st.tets, friction);
                self.deepest_contact = self.deepest_contact.max(d);
            }
            // What the volume and contact pushes moved into the ground comes back onto it (no
            // friction: that was applied once, above).
            if let Some(y) = self.scene.ground {
                for (x, &w) in self.st.x.iter_mut().zip(&self.st.inv_mass) {
                    if w > 0.0 && x[1] < y {
                        x[1] = y;
                    }
                }
            }
        }
        let st = &mut self.st;
        let inv_dt = 1.0 / dt;
        for i in 0..st.x.len() {
            let v = scale(sub(st.x[i], st.x_prev[i]), inv_dt);
            let speed = norm(v);
            st.v[i] = if speed > self.speed_cap {
                scale(v, self.speed_cap / speed)
            } else {
                v
            };
        }
        if let Some(plastic) = &self.plastic {
            if self.step % PLASTIC_EVERY == 0 {
                for t in 0..st.tets.len() {
                    flow(st, t, plastic);
                }
            }
        }
    }

    /// One sweep over the tets, in tet order: the deviatoric, then the volume constraint.
    fn project_tets(&mut self) {
        let (mu, lambda, damping, dt) = (self.mu, self.lambda, self.material.damping, self.dt);
        let st = &mut self.st;
        for t in 0..st.tets.len() {
            let f = st.deformation(t);
            let r = rotation(&f, &mut st.q[t], 2);
            let mut diff = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    diff[i][j] = f[i][j] - r[i][j];
                }
            }
            let cd = diff.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
            if cd > 1e-12 {
                let gd = diff.map(|row| row.map(|x| x / cd));
                st.project(t, cd, &gd, 1.0 / (2.0 * mu * st.tet_weight[t]), damping, dt);
            }
            let f = st.deformation(t);
            let ch = det(&f) - 1.0;
            let gh = cofactor(&f);
            st.project(t, ch, &gh, 1.0 / (lambda * st.tet_weight[t]), damping, dt);
        }
    }

    /// The fracture step after a substep: every tet's stress (in parallel, rotated back to the
    /// rest frame) and stretch, the faces the criterion separates ([`Fracture::step`]), and the
    /// node duplication that splits them.
    fn fracture_step(&mut self) {
        if !self.breakable {
            return;
        }
        let (st, mu, lambda) = (&self.st, self.mu, self.lambda);
        let per_tet: Vec<(M3, M3, f64)> = (0..st.tets.len())
            .into_par_iter()
            .map(|t| {
                let f = st.deformation(t);
                let mut q = st.q[t];
                let r = rotation(&f, &mut q, 1);
                let sigma = cauchy(&f, &r, mu, lambda);
                let tension = sigma.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
                // Rotated back to the rest frame, so neighbours average and rest normals apply.
                let local = mat_mul(&transpose(&r), &mat_mul(&sigma, &r));
                let ft = mat_mul(&st.shape(t), &st.b0[t]);
                (local, mat_mul(&transpose(&ft), &ft), tension)
            })
            .collect();
        let stress: Vec<M3> = per_tet.iter().map(|p| p.0).collect();
        let strain: Vec<M3> = per_tet.iter().map(|p| p.1).collect();
        let tension: Vec<f64> = per_tet.iter().map(|p| p.2).collect();
        let taken = self.fracture.step(
            &self.faces,
            &stress,
            &strain,
            &tension,
            self.max_separations,
        );
        if taken.is_empty() {
            return;
        }
        let t = self.time();
        for &fi in &taken {
            self.flag_time[fi] = t;
        }
        self.flagged_count += taken.len();
        let before = self.st.x.len();
        split(&mut self.st, &self.faces, &self.fracture.flagged);
        if self.st.x.len() != before {
            self.contact.refresh(&self.st.tets, self.st.x.len());
        }
    }

    /// The output: the animation on the final node set, the slits that never opened closed
    /// ([`heal_slits`]), the separated faces and their times, and the statistics.
    fn finish(mut self, frames: Vec<Vec<Vec3>>) -> SimOutcome {
        let (scene, faces) = (self.scene, &self.faces);
        let healed = heal_slits(
            &self.st.tets,
            &self.st.rest_vertex,
            &self.st.parent,
            &frames,
            faces,
            &mut self.fracture.flagged,
            self.options.heal_slits * self.fracture.mean_edge,
        );
        // Gripped and prescribed rest vertices do not move when contact is settled.
        let mut fixed = vec![false; scene.rest.len()];
        for (j, &r) in self.st.rest_vertex.iter().enumerate() {
            if self.st.group[j] != u32::MAX || !(self.st.inv_mass[j] > 0.0) {
                fixed[r as usize] = true;
            }
        }
        let inv_mass = inverse_masses(
            &healed.tets,
            &self.st.tet_mass,
            healed.rest_vertex.len(),
            |j| fixed[healed.rest_vertex[j] as usize],
        );
        let mut frames_out = healed.frames;
        // The volume limit holds while settling, on the rest shapes, as in the simulation
        // (elastic materials only: it is not applied to plastic flow).
        // Healing keeps the tets (and their order), so their rest shapes are the simulation's.
        let rest_shapes: Option<Vec<(M3, f64)>> = self.plastic.is_none().then(|| {
            let st = &self.st;
            st.b0
                .iter()
                .zip(&st.rest_edges)
                .map(|(b, e)| (*b, mean_edge(e)))
                .collect()
        });
        let settled = Settling {
            tets: &healed.tets,
            rest_vertex: &healed.rest_vertex,
            inv_mass: &inv_mass,
            ground: scene.ground,
            cell: self.contact.cell(),
            rest_shapes: rest_shapes.as_deref(),
        }
        .frames(&mut frames_out);
        let tets = healed.tets;
        let n = healed.rest_vertex.len();
        let rest_positions: Vec<Vec3> = healed
            .rest_vertex
            .iter()
            .map(|&r| scene.rest[r as usize])
            .collect();
        let mut crack_tets = Vec::new();
        let mut crack_times = Vec::new();
        for (fi, pair) in faces.interior.iter().enumerate() {
            if !self.fracture.flagged[fi] {
                continue;
            }
            let mut a = pair[0].nodes(&tets);
            let mut b = pair[1].nodes(&tets);
            a.sort_unstable();
            b.sort_unstable();
            if a != b {
                crack_tets.push([pair[0].tet, pair[1].tet]);
                crack_times.push(self.flag_time[fi]);
            }
        }
        let times: Vec<f64> = (0..frames.len())
            .map(|f| f as f64 / self.options.fps)
            .collect();
        let (_, pieces) = tet_components(&tets, n);
        let separated_faces = crack_tets.len();
        let animation = LowresAnimation {
            rest_positions,
            tets,
            times,
            frames: frames_out,
            crack_tets: Some(crack_tets),
            crack_times: Some(crack_times),
            node_origin: Some(healed.rest_vertex),
        };
        SimOutcome {
            animation,
            pieces,
            flagged_faces: self.flagged_count,
            separated_faces,
            healed_faces: healed.closed,
            substeps: self.step,
            deepest_contact: self.deepest_contact,
            settled_contact: settled,
        }
    }
}

/// Inverse mass of each of `node_count` nodes: a quarter of each of its tets' `tet_mass`, and 0
/// for a node that is `held` (gripped, prescribed) or has no mass.
fn inverse_masses(
    tets: &[[u32; 4]],
    tet_mass: &[f64],
    node_count: usize,
    held: impl Fn(usize) -> bool,
) -> Vec<f64> {
    let mut mass = vec![0.0; node_count];
    for (tet, &m) in tets.iter().zip(tet_mass) {
        for &n in tet {
            mass[n as usize] += m / 4.0;
        }
    }
    mass.iter()
        .enumerate()
        .map(|(n, &m)| if held(n) || !(m > 0.0) { 0.0 } else { 1.0 / m })
        .collect()
}

/// The fastest any node may move: 1.5 × the fastest thing in the scene + 1 m/s. A tet crushed
/// flat can pop back in one substep, and without this cap the energy of that pop throws small
/// pieces away. Fails when anything crosses half the smallest edge in one substep of `dt`.
fn speed_cap(scene: &Scene, options: &SimOptions, dt: f64) -> Result<f64, SimError> {
    let min_edge = scene
        .tets
        .iter()
        .flat_map(|t| {
            let p = t.map(|v| scene.rest[v as usize]);
            EDGES.map(|(a, b)| distance(p[a], p[b]))
        })
        .fold(f64::INFINITY, f64::min);
    let g = norm(scene.gravity);
    let mut fastest: Vec<(&'static str, f64)> = Vec::new();
    for s in &scene.spheres {
        fastest.push(("the projectile", norm(s.velocity)));
    }
    for p in &scene.plates {
        fastest.push(("a plate", norm(p.velocity)));
    }
    for grp in &scene.prescribed {
        fastest.push(("a prescribed node group", norm(grp.velocity)));
    }
    let fall = scene
        .positions
        .iter()
        .zip(&scene.velocities)
        .map(|(p, v)| {
            // With a ground, the fastest a node falls is onto it; without, for the whole run.
            match scene.ground {
                Some(y) => (dot(*v, *v) + 2.0 * g * (p[1] - y).max(0.0)).sqrt(),
                None => norm(*v) + g * options.duration,
            }
        })
        .fold(0.0, f64::max);
    fastest.push(("the falling object", fall));
    let cap = 1.5 * fastest.iter().map(|f| f.1).fold(0.0, f64::max) + 1.0;
    for (what, speed) in fastest {
        if speed * dt > 0.5 * min_edge {
            return Err(SimError::Unstable {
                what,
                per_step: speed * dt,
                edge: min_edge,
            });
        }
    }
    Ok(cap)
}

/// Per interior face: the traction at which it separates and its stretch limit, both scaled by
/// the scene's multiplier and a jitter drawn from `(seed, face)`.
fn face_limits(scene: &Scene, material: &Material, seed: u64, k: usize) -> (Vec<f64>, Vec<f64>) {
    let base_strength: Vec<f64> = (0..k)
        .map(|f| {
            let mult = scene.face_strength.as_ref().map_or(1.0, |s| s[f]);
            let u = unit_hash(seed, f as u64);
            mult * (1.0 + material.strength_jitter * (2.0 * u - 1.0))
        })
        .collect();
    let breakable = material.breakable();
    let stretch_limit: Vec<f64> = base_strength
        .iter()
        .map(|&r| {
            if breakable {
                1.0 + (material.crack_stretch - 1.0) * r
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let face_strength: Vec<f64> = base_strength
        .iter()
        .map(|&r| material.strength * r)
        .collect();
    (face_strength, stretch_limit)
}

/// Positional contact with friction: push `x` out along `normal` by `depth`, then cancel the
/// tangential slip relative to the collider (`surface_move` this substep) up to `μ · depth`.
fn contact(x: &mut Vec3, x_prev: Vec3, normal: Vec3, depth: f64, surface_move: Vec3, mu: f64) {
    *x = add(*x, scale(normal, depth));
    let rel = sub(sub(*x, x_prev), surface_move);
    let tangential = sub(rel, scale(normal, dot(rel, normal)));
    let slip = norm(tangential);
    if slip > 0.0 {
        let cancel = if slip <= mu * depth {
            1.0
        } else {
            mu * depth / slip
        };
        *x = sub(*x, scale(tangential, cancel));
    }
}

fn collide(st: &mut State, scene: &Scene, mu: f64, t: f64, dt: f64) {
    for i in 0..st.x.len() {
        if st.inv_mass[i] == 0.0 {
            continue;
        }
        if let Some(y) = scene.ground {
            if st.x[i][1] < y {
                let depth = y - st.x[i][1];
                contact(
                    &mut st.x[i],
                    st.x_prev[i],
                    [0.0, 1.0, 0.0],
                    depth,
                    [0.0; 3],
                    mu,
                );
            }
        }
        for s in scene.spheres.iter().filter(|s| t <= s.release) {
            let c = add(s.center, scale(s.velocity, t));
            let d = sub(st.x[i], c);
            let r = norm(d);
            if r < s.radius && r > 0.0 {
                let nrm = scale(d, 1.0 / r);
                // Frictionless: a projectile shoves what it hits, it does not carry it along.
                contact(
                    &mut st.x[i],
                    st.x_prev[i],
                    nrm,
                    s.radius - r,
                    scale(s.velocity, dt),
                    0.0,
                );
            }
        }
        for p in scene.plates.iter().filter(|p| t <= p.release) {
            let o = add(p.point, scale(p.velocity, t));
            let s = dot(sub(st.x[i], o), p.normal);
            if s < 0.0 {
                contact(
                    &mut st.x[i],
                    st.x_prev[i],
                    p.normal,
                    -s,
                    scale(p.velocity, dt),
                    mu,
                );
            }
        }
    }
}

/// Multiplicative plastic flow (volume preserving): the deviatoric part of the elastic log
/// strain beyond `yield_strain` moves, at `plastic_rate`, into the plastic deformation, which
/// is folded into the tet's rest-shape inverse `B = Dm⁻¹ Fp⁻¹`. Flow that would stretch an edge
/// of the plastic rest shape beyond `max_stretch` × its original length is halved until it does
/// not (or dropped), so the total stretch of a plastic element stays bounded.
fn flow(st: &mut State, t: usize, material: &Material) {
    let fe = st.deformation(t);
    let c = mat_mul(&transpose(&fe), &fe);
    // Cheap test first: for small strains the deviatoric log strain is about half the
    // deviatoric part of C = FᵀF, so most tets below yield skip the eigen-decomposition.
    let mean_c = (c[0][0] + c[1][1] + c[2][2]) / 3.0;
    let mut dev_c = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            let d = c[i][j] - if i == j { mean_c } else { 0.0 };
            dev_c += d * d;
        }
    }
    if 0.5 * dev_c.sqrt() < 0.8 * material.yield_strain {
        return;
    }
    let (eig, v) = sym_eigen(c);
    if eig.iter().any(|&e| !(e > 1e-8)) {
        return; // inverted or crushed: leave it to the elastic constraints
    }
    let eps = eig.map(|e| 0.5 * e.ln());
    let mean = (eps[0] + eps[1] + eps[2]) / 3.0;
    let dev = eps.map(|e| e - mean);
    let size = (dev[0] * dev[0] + dev[1] * dev[1] + dev[2] * dev[2]).sqrt();
    if !(size > material.yield_strain) {
        return;
    }
    let mut amount = material.plastic_rate * (size - material.yield_strain) / size;
    for _ in 0..4 {
        // B ← B V diag(exp(−Δ)) Vᵀ with Δ = amount · dev.
        let d = dev.map(|x| (-amount * x).exp());
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = (0..3).map(|k| v[i][k] * d[k] * v[j][k]).sum();
            }
        }
        let nb = mat_mul(&st.b[t], &r);
        if !material.max_stretch.is_finite()
            || within_stretch(&nb, &st.rest_edges[t], material.max_stretch)
        {
            st.b[t] = nb;
            return;
        }
        amount *= 0.5;
    }
}

/// Whether every edge of the plastic rest shape `B⁻¹` is at most `limit` × its rest length.
fn within_stretch(b: &M3, rest: &[f64; 6], limit: f64) -> bool {
    let Some(dp) = inverse(b) else {
        return false;
    };
    let e = [[0.0; 3], col(&dp, 0), col(&dp, 1), col(&dp, 2)];
    EDGES
        .iter()
        .zip(rest)
        .all(|(&(a, c), &l)| distance(e[a], e[c]) <= limit * l)
}

/// Apply the separated-face flags: duplicate nodes and extend every per-node array. A copy
/// takes its parent's position, velocity, prescribed group and anchor.
fn split(st: &mut State, faces: &RestFaces, flagged: &[bool]) {
    let (tets, rest_vertex) = duplicate_nodes(&st.tets, &st.rest_vertex, faces, flagged);
    let old = st.x.len();
    if rest_vertex.len() == old {
        return;
    }
    let mut parent_of_new = vec![u32::MAX; rest_vertex.len() - old];
    for (t, tet) in tets.iter().enumerate() {
        for (c, &nn) in tet.iter().enumerate() {
            if nn as usize >= old && parent_of_new[nn as usize - old] == u32::MAX {
                parent_of_new[nn as usize - old] = st.tets[t][c];
            }
        }
    }
    for &p in &parent_of_new {
        let p = p as usize;
        st.x.push(st.x[p]);
        st.x_prev.push(st.x_prev[p]);
        st.v.push(st.v[p]);
        st.group.push(st.group[p]);
        st.anchor.push(st.anchor[p]);
        st.parent.push(p as u32);
    }
    st.tets = tets;
    st.rest_vertex = rest_vertex;
    st.update_masses();
}

#[cfg(test)]
mod tests {
    use super::{
        cofactor, det, distance, edge_matrix, inverse, keep_volume, mat_mul, mean_edge,
        node_gradients, EDGES, MIN_VOLUME, VOLUME_STEP,
    };
    use crate::mesh::vec3::{norm, Vec3};

    const REST: [Vec3; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];

    /// The volume limit on one free tet of rest corners [`REST`] deformed to `x`: the new
    /// corners, det F after, and the largest move of a corner.
    fn limited(x: [Vec3; 4]) -> ([Vec3; 4], f64, f64) {
        let b = inverse(&edge_matrix(REST)).unwrap();
        let edge = mean_edge(&EDGES.map(|(a, c)| distance(REST[a], REST[c])));
        let mut y = x.to_vec();
        keep_volume(&mut y, &[1.0; 4], [0, 1, 2, 3], &b, edge, MIN_VOLUME, None);
        let y: [Vec3; 4] = [y[0], y[1], y[2], y[3]];
        let j = det(&mat_mul(&edge_matrix(y), &b));
        let moved = (0..4).map(|k| distance(y[k], x[k])).fold(0.0, f64::max);
        (y, j, moved)
    }

    #[test]
    fn a_squeezed_tet_is_pushed_back_to_the_volume_limit_in_one_call() {
        // Flattened to 20 % of its height: the push is short, so it is taken whole (one
        // linearised step of the cubic det F: to the limit within a little).
        let (_, j, moved) = limited([REST[0], REST[1], REST[2], [0.0, 0.0, 0.2]]);
        assert!((j - MIN_VOLUME).abs() < 0.01, "det F {j}");
        assert!(moved < 0.2);
    }

    #[test]
    fn a_crushed_tet_never_throws_a_node_further_than_the_step_bound() {
        // Crushed almost onto a line, where the gradient of det F nearly vanishes: one
        // linearised step from here would move a node by tens of edges.
        let x = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1e-3, 0.0],
            [0.5, 0.0, 1e-3],
        ];
        let b = inverse(&edge_matrix(REST)).unwrap();
        let f = mat_mul(&edge_matrix(x), &b);
        let grads = node_gradients(&cofactor(&f), &b);
        let wsum: f64 = grads.iter().map(|g| norm(*g) * norm(*g)).sum();
        let linear =
            grads.iter().map(|g| norm(*g)).fold(0.0, f64::max) * (MIN_VOLUME - det(&f)) / wsum;
        let edge = mean_edge(&EDGES.map(|(a, c)| distance(REST[a], REST[c])));
        assert!(
            linear > 10.0 * edge,
            "the case must be one that throws ({linear})"
        );

        let (_, j, moved) = limited(x);
        let bound = VOLUME_STEP * edge;
        assert!(moved <= bound + 1e-12, "moved {moved}, bound {bound}");
        assert!(
            j > det(&f),
            "the push must still restore volume ({} → {j})",
            det(&f)
        );
    }
}
