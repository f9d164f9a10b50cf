//! The stress proxy and ψ = s · (1 + (d/w)²), evaluated directly (`DESIGN.md` §3).
//!
//! d(x) is the exact Euclidean distance to the low-res crack triangles, found through a
//! [`TriangleBvh`]. The gradient uses ∇(d²) = 2 (x − c(x)), c the closest crack point, which
//! is smooth through the crack itself (d² is, d is not).
//!
//! Default stress band width: **w = 1.5 × the mean edge length of the low-res crack** (each
//! undirected edge once). With it, ψ doubles at 1.5 edge lengths from the crack: the refined
//! crack may wander about a low-res tet from the simulated one, rarely more.

use std::collections::BTreeSet;
use std::sync::Arc;

use super::voxelized::Exterior;
use super::{check_mesh, positive, FieldError, SeparationField, StrengthField};
use crate::lowres::Crack;
use crate::mesh::bvh::TriangleBvh;
use crate::mesh::vec3::{distance, norm, sub, triangle_normal2, Vec3};

/// Options of [`StressField`].
#[derive(Debug, Clone, Default)]
pub struct StressOptions {
    /// Stress band width w (scene units). Default [`default_width`]: 1.5 × the mean crack edge.
    pub width: Option<f64>,
    /// The exterior surface E (#V × 3 vertices, #F × 3 faces, closed): s = 1 outside it. Default
    /// none: the strength field applies everywhere.
    pub surface: Option<(Vec<Vec3>, Vec<[u32; 3]>)>,
    /// Width of the blend to s = 1 outside E. Default w / 4.
    pub surface_width: Option<f64>,
    /// Voxel of E's signed-distance grid. Default a third of `surface_width` (at most 128³ nodes).
    pub surface_voxel: Option<f64>,
}

/// The mean length of the distinct edges of `faces` (#F × 3 into `vertices` #V × 3).
pub fn mean_edge_length(vertices: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    let edges: BTreeSet<(u32, u32)> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |i| (f[i].min(f[(i + 1) % 3]), f[i].max(f[(i + 1) % 3]))))
        .collect();
    let total: f64 = edges
        .iter()
        .map(|&(a, b)| distance(vertices[a as usize], vertices[b as usize]))
        .sum();
    total / edges.len().max(1) as f64
}

/// The default stress band width in mean crack edges (see the module doc).
///
/// Not wider: 3 lets the crack travel farther (refined at 30,000 vertices with rock, mean over
/// three seeds: Voronoi bunny RMS departure 0.253 → 0.276 ℓ, wavy block 0.261 → 0.311 ℓ; with
/// rock veins twice as wide, Voronoi rigid-body inputs of five meshes cut in 12 pieces reach
/// 0.29–0.32 ℓ, all valid since the guard keeps faces from folding onto each other,
/// [`crate::refine::guard`]'s `FOLD_COS`). But the pieces then stop being themselves: whole
/// cut planes shift to a grain boundary, and pieces 4–5 ℓ across change their volume by up to
/// 18 % (homer, 0.82 of its input piece; koala 1.14). With this width the worst piece of four
/// of those meshes stays within 9 % of its input, the koala's smallest (581 tets) at 1.13.
pub const WIDTH_EDGES: f64 = 1.5;

/// The default stress band width: [`WIDTH_EDGES`] × [`mean_edge_length`] of the crack.
pub fn default_width(vertices: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    WIDTH_EDGES * mean_edge_length(vertices, faces)
}

/// ψ = s · (1 + (d/w)²), with s = 1 outside the exterior surface when one is given.
pub struct StressField {
    strength: Arc<dyn StrengthField>,
    crack: TriangleBvh,
    area: f64,
    mean_edge: f64,
    width: f64,
    inv_w2: f64,
    exterior: Option<Exterior>,
}

impl StressField {
    /// ψ for `strength` and the crack triangles `faces` (#F × 3 into `vertices` #V × 3, e.g. a
    /// [`Crack`]'s or a refined crack's).
    pub fn new(
        strength: Arc<dyn StrengthField>,
        vertices: &[Vec3],
        faces: &[[u32; 3]],
        options: &StressOptions,
    ) -> Result<Self, FieldError> {
        check_mesh(
            "crack",
            vertices,
            faces,
            "ψ needs the low-res crack; without one, use the strength field alone",
        )?;
        let mean_edge = mean_edge_length(vertices, faces);
        let width = match options.width {
            Some(w) => positive("width", w)?,
            None => WIDTH_EDGES * mean_edge,
        };
        if !(width > 0.0) {
            return Err(FieldError::Parameter {
                name: "width",
                value: width,
                why: "the crack's edges have zero length; give the width explicitly",
            });
        }
        let exterior = match &options.surface {
            Some((v, f)) => Some(Exterior::new(
                v,
                f,
                options.surface_width.unwrap_or(0.25 * width),
                options.surface_voxel,
            )?),
            None => None,
        };
        let area = faces
            .iter()
            .map(|f| {
                0.5 * norm(triangle_normal2(
                    vertices[f[0] as usize],
                    vertices[f[1] as usize],
                    vertices[f[2] as usize],
                ))
            })
            .sum();
        Ok(StressField {
            strength,
            crack: TriangleBvh::build(vertices, faces),
            area,
            mean_edge,
            width,
            inv_w2: 1.0 / (width * width),
            exterior,
        })
    }

    /// ψ for `strength` and a low-res [`Crack`].
    pub fn from_crack(
        strength: Arc<dyn StrengthField>,
        crack: &Crack,
        options: &StressOptions,
    ) -> Result<Self, FieldError> {
        Self::new(strength, &crack.vertices, &crack.faces, options)
    }

    /// The stress band width w in use.
    pub fn width(&self) -> f64 {
        self.width
    }

    /// The mean length of the crack's distinct edges ([`mean_edge_length`]).
    pub fn mean_edge(&self) -> f64 {
        self.mean_edge
    }

    /// The total area of the crack triangles.
    pub fn area(&self) -> f64 {
        self.area
    }

    /// The crack's BVH.
    pub fn crack(&self) -> &TriangleBvh {
        &self.crack
    }

    /// The strength field.
    pub fn strength_source(&self) -> &Arc<dyn StrengthField> {
        &self.strength
    }

    /// s and ∇s, with s = 1 outside E.
    #[inline]
    pub fn strength_at(&self, x: Vec3) -> (f64, Vec3) {
        let (s, ds) = self.strength.eval(x);
        match &self.exterior {
            Some(e) => e.apply(x, s, ds),
            None => (s, ds),
        }
    }

    /// d(x), the distance to the crack.
    pub fn distance(&self, x: Vec3) -> f64 {
        self.crack.closest(x).0.sqrt()
    }

    /// A one-line description.
    pub fn describe(&self) -> String {
        format!(
            "ψ: {} with stress w={:.4}{}",
            self.strength.describe(),
            self.width,
            if self.exterior.is_some() {
                ", s=1 outside E"
            } else {
                ""
            }
        )
    }
}

impl SeparationField for StressField {
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        let (s, ds) = self.strength_at(x);
        let (d2, c, _) = self.crack.closest(x);
        let f = 1.0 + d2 * self.inv_w2;
        let r = sub(x, c);
        let k = 2.0 * s * self.inv_w2;
        (s * f, [0, 1, 2].map(|a| ds[a] * f + k * r[a]))
    }

    fn strength(&self, x: Vec3) -> f64 {
        self.strength_at(x).0
    }
}
