//! Stage ②: the separation field ψ(x) = s(x) · (1 + (d(x)/w)²) (`DESIGN.md` §3).
//!
//! [`SeparationField`] is the contract the refinement stage samples; strength fields, the
//! stress proxy and the narrow-band sampler implement it.
//!
//! - Strength s(x) ∈ [s_min, 1] ([`StrengthField`]): [`preset`] (procedural solid textures:
//!   uniform, rock, clay, wood, marble, glass), [`volume::Volume`] (a 3-D array, e.g. a CT
//!   scan), [`voxelized::Voxelized`] (weak or strong inside a closed mesh), and
//!   [`compose::Compose`] (min, max, product, weighted blend of strength fields).
//! - The stress proxy ([`stress::StressField`]): d(x), the exact distance to the low-res crack
//!   triangles through a [`TriangleBvh`](crate::mesh::bvh::TriangleBvh), and ψ = s · (1 + (d/w)²), optionally with s = 1
//!   outside the exterior surface E.
//! - Fast sampling ([`band::NarrowBand`]): ψ precomputed on a block-sparse grid around the
//!   low-res crack (each block filled on first touch), trilinear, with the exact gradient of
//!   the interpolant.
//!
//! Every field is a pure function of its inputs and seed, so bulk sampling ([`sample_many`])
//! is parallel and bit-for-bit deterministic whatever the thread count.

pub mod band;
pub mod compose;
pub mod grid;
pub mod noise;
pub mod preset;
pub mod stress;
pub mod volume;
pub mod voxelized;

use std::sync::Arc;

use rayon::prelude::*;
use thiserror::Error;

use crate::mesh::Vec3;

pub use band::{BandOptions, NarrowBand};
pub use compose::{Compose, ComposeOp};
pub use preset::{preset, PresetParams, PRESETS, PRESET_DEFAULTS};
pub use stress::{StressField, StressOptions, WIDTH_EDGES};
pub use volume::{Outside, Volume, VolumeOptions};
pub use voxelized::Voxelized;

/// Check a triangle mesh: finite vertices, face ids in range, at least one face.
///
/// `vertices`: #V × 3; `faces`: #F × 3. `what` names the mesh in the error.
pub fn check_mesh(
    what: &'static str,
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    fix_empty: &'static str,
) -> Result<(), FieldError> {
    if faces.is_empty() {
        return Err(FieldError::Empty {
            what,
            fix: fix_empty,
        });
    }
    if let Some(i) = vertices
        .iter()
        .position(|v| v.iter().any(|x| !x.is_finite()))
    {
        return Err(FieldError::NotFinite {
            what: if what == "crack" {
                "crack vertices"
            } else {
                "mesh vertices"
            },
            index: i,
        });
    }
    for (k, f) in faces.iter().enumerate() {
        if let Some(&v) = f.iter().find(|&&v| v as usize >= vertices.len()) {
            return Err(FieldError::FaceIndex {
                what,
                face: k,
                vertex: v,
                count: vertices.len(),
            });
        }
    }
    Ok(())
}

/// A separation field ψ > 0 over material space, with its gradient and the strength behind it.
///
/// Implementations are immutable once built and sampled from many threads at once.
/// [`Uniform`] is the simplest one: constant ψ, so the flow is pure area minimisation.
pub trait SeparationField: Send + Sync {
    /// ψ(x) and ∇ψ(x) at material point `x`. The gradient is the exact gradient of the values
    /// this method returns (of the interpolant, for sampled fields), so finite differences of
    /// `sample` agree with it.
    fn sample(&self, x: Vec3) -> (f64, Vec3);

    /// [`sample`](Self::sample) at every point of `points` (#P × 3), into `psi` (#P) and `grad`
    /// (#P × 3), sequentially, with the same values. Fields may override it to avoid a dynamic
    /// call per point ([`sample_many`] calls it per chunk).
    fn sample_slice(&self, points: &[Vec3], psi: &mut [f64], grad: &mut [Vec3]) {
        for ((x, p), g) in points.iter().zip(psi).zip(grad) {
            (*p, *g) = self.sample(*x);
        }
    }

    /// The material strength s(x) ∈ [s_min, 1] alone (low = weak = easier to break), used to
    /// report how weak the material along a crack is.
    fn strength(&self, x: Vec3) -> f64;

    /// The strength field behind ψ when ψ = s (a pure strength field, no stress proxy), so it
    /// can be composed or given a stress proxy; `None` otherwise (the default).
    fn strength_field(&self) -> Option<Arc<dyn StrengthField>> {
        None
    }

    /// The narrow band behind this field when it is one (to report its size or fill it up
    /// front); `None` otherwise (the default).
    fn narrow_band(&self) -> Option<&NarrowBand> {
        None
    }
}

/// A constant field: ψ = s everywhere (no stress proxy), zero gradient.
#[derive(Debug, Clone, Copy)]
pub struct Uniform {
    /// The constant strength, in (0, 1].
    pub strength: f64,
}

impl SeparationField for Uniform {
    fn sample(&self, _x: Vec3) -> (f64, Vec3) {
        (self.strength, [0.0; 3])
    }

    fn strength(&self, _x: Vec3) -> f64 {
        self.strength
    }

    fn strength_field(&self) -> Option<Arc<dyn StrengthField>> {
        Some(Arc::new(*self))
    }
}

/// A material strength s(x) ∈ [s_min, 1] with its gradient (low = weak = easier to break).
///
/// Implementations are immutable, pure functions of the point (and their seed), and sampled
/// from many threads at once.
pub trait StrengthField: Send + Sync {
    /// s(x) and ∇s(x). The gradient is exact for the returned values, except on the measure-zero
    /// sets where the field has a kink (cell boundaries of `min`/`max`, Worley cell switches).
    fn eval(&self, x: Vec3) -> (f64, Vec3);

    /// The lower bound s_min > 0 of the values.
    fn s_min(&self) -> f64;

    /// The size of the smallest feature in scene units (a weak band's width), to choose a
    /// sampling voxel; infinite for a constant field.
    fn feature_size(&self) -> f64 {
        f64::INFINITY
    }

    /// A short human-readable description.
    fn describe(&self) -> String;
}

impl StrengthField for Uniform {
    fn eval(&self, _x: Vec3) -> (f64, Vec3) {
        (self.strength, [0.0; 3])
    }

    fn s_min(&self) -> f64 {
        self.strength
    }

    fn describe(&self) -> String {
        format!("uniform({})", self.strength)
    }
}

/// A strength field used as a separation field: ψ = s, ∇ψ = ∇s (no stress proxy).
#[derive(Clone)]
pub struct StrengthOnly(pub Arc<dyn StrengthField>);

impl SeparationField for StrengthOnly {
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        self.0.eval(x)
    }

    fn strength(&self, x: Vec3) -> f64 {
        self.0.eval(x).0
    }

    fn strength_field(&self) -> Option<Arc<dyn StrengthField>> {
        Some(self.0.clone())
    }
}

/// What is wrong with the input of a field; each message says how to fix it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FieldError {
    /// No preset of that name.
    #[error("unknown strength preset {name:?}; valid presets are {}", PRESETS.join(", "))]
    UnknownPreset {
        /// The name given.
        name: String,
    },
    /// A parameter outside its valid range.
    #[error("{name} = {value}: {why}")]
    Parameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range, and what to do.
        why: &'static str,
    },
    /// Arrays of inconsistent sizes.
    #[error("{what}: {why}")]
    Shape {
        /// The array.
        what: &'static str,
        /// What was expected.
        why: String,
    },
    /// A NaN or infinite value in the input.
    #[error("{what}[{index}] is not finite (NaN or infinity); fill or remove it")]
    NotFinite {
        /// The array.
        what: &'static str,
        /// The first offending flat index.
        index: usize,
    },
    /// A face refers to a vertex that does not exist.
    #[error("{what} face {face} refers to vertex {vertex}, but there are only {count} vertices")]
    FaceIndex {
        /// The mesh.
        what: &'static str,
        /// The face.
        face: usize,
        /// The vertex id.
        vertex: u32,
        /// Vertex count.
        count: usize,
    },
    /// A mesh without faces where one is needed.
    #[error("{what} has no faces; {fix}")]
    Empty {
        /// The mesh.
        what: &'static str,
        /// What to do.
        fix: &'static str,
    },
    /// The sampling grid would be larger than the memory budget.
    #[error("{what} would need {bytes} bytes (more than the {budget}-byte budget); use a coarser voxel than {voxel}")]
    TooLarge {
        /// The grid.
        what: &'static str,
        /// Bytes needed.
        bytes: u64,
        /// The budget.
        budget: u64,
        /// The voxel size asked for.
        voxel: f64,
    },
    /// Composition of fields that are not pure strength fields, or of nothing.
    #[error("{0}")]
    Compose(String),
}

/// Check a parameter that must be finite and positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, FieldError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(FieldError::Parameter {
            name,
            value,
            why: "must be a finite number greater than 0",
        })
    }
}

/// Check a strength bound s_min ∈ (0, 1].
pub(crate) fn check_s_min(name: &'static str, value: f64) -> Result<f64, FieldError> {
    if value > 0.0 && value <= 1.0 {
        Ok(value)
    } else {
        Err(FieldError::Parameter {
            name,
            value,
            why: "a strength must be in (0, 1]: s_min > 0 keeps ψ positive",
        })
    }
}

/// ψ and ∇ψ at every point, in parallel (rayon), in point order.
///
/// `points`: #P × 3. Returns (#P ψ values, #P × 3 gradients). Each value depends only on its
/// point, so the result is the same bit for bit whatever the number of threads.
pub fn sample_many(field: &dyn SeparationField, points: &[Vec3]) -> (Vec<f64>, Vec<Vec3>) {
    const CHUNK: usize = 4096;
    let mut psi = vec![0.0; points.len()];
    let mut grad = vec![[0.0; 3]; points.len()];
    psi.par_chunks_mut(CHUNK)
        .zip(grad.par_chunks_mut(CHUNK))
        .zip(points.par_chunks(CHUNK))
        .for_each(|((p, g), x)| field.sample_slice(x, p, g));
    (psi, grad)
}

/// The strength s at every point, in parallel, in point order (`points`: #P × 3).
pub fn strength_many(field: &dyn SeparationField, points: &[Vec3]) -> Vec<f64> {
    points.par_iter().map(|&x| field.strength(x)).collect()
}

/// The smooth step 3t² − 2t³ on [0, 1] (0 below, 1 above) and its derivative.
#[inline]
pub(crate) fn smoothstep(t: f64) -> (f64, f64) {
    if t <= 0.0 {
        (0.0, 0.0)
    } else if t >= 1.0 {
        (1.0, 0.0)
    } else {
        (t * t * (3.0 - 2.0 * t), 6.0 * t * (1.0 - t))
    }
}
