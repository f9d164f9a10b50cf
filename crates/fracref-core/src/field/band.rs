//! ψ precomputed on a sparse narrow band around the low-res crack, for fast sampling.
//!
//! Material space is tiled by blocks of 8 × 8 × 8 cells of side `voxel`. A block belongs to the
//! band's **cover** when its centre lies within `radius` + its half-diagonal of the crack, so
//! every point within `radius` of the crack is in a covered block and memory follows the crack's
//! area, not its bounding box's volume (the only dense part is a table of one `u32` per block of
//! the band's bounding box). Each block stores ψ at its own 9 × 9 × 9 nodes as `f32` (shared
//! faces are duplicated, so a lookup touches one block).
//!
//! **Lazy fill.** Building only finds the cover; a block's values are computed the first time a
//! sample lands in it (one `OnceLock` per block: filled exactly once, thread-safe), or all at
//! once with [`BandOptions::eager`] / [`NarrowBand::fill_all`]. A block's values depend only on
//! its coordinates, so lazy and eager bands are identical bit for bit, whatever the thread count
//! and sampling order. A fill finds the few crack triangles that can be closest to any of the
//! block's nodes once (from the BVH) and scans only them per node; the node values equal the
//! direct evaluation of ψ ([`StressField::sample`]) bit for bit.
//!
//! **Default voxel.** The refinement resolves features down to its target edge, about 1/8 of
//! the mean low-res crack edge ℓ; a finer voxel only costs fill time. So the default is half the
//! strength field's smallest feature, clamped to [ℓ/8, w/4] (w the stress band width, 1.5 ℓ by
//! default), then coarsened if the cover would exceed [`DEFAULT_BAND_BYTES`]. See
//! [`default_voxel`].
//!
//! **Sampling rule.** A point inside a covered block gets the trilinear interpolant of the
//! block's nodes and the exact gradient of that interpolant (so finite differences of the
//! returned values agree with the returned gradient). Any other point (farther than `radius`
//! from the crack, roughly) gets the direct evaluation of the same ψ. The two agree to the
//! interpolation error at the band's edge; the refined crack lives well inside the band.

use std::sync::{Arc, OnceLock};

use rayon::prelude::*;

use super::grid::trilinear;
use super::stress::StressField;
use super::{positive, FieldError, SeparationField};
use crate::mesh::bvh::Aabb;
use crate::mesh::tri::closest_point_triangle;
use crate::mesh::vec3::{dot, sub};
use crate::mesh::Vec3;

/// Cells per block side.
pub const BLOCK: usize = 8;
const NODES: usize = BLOCK + 1;
/// Nodes per block (9³).
pub const BLOCK_NODES: usize = NODES * NODES * NODES;
/// Memory budget of one band (its whole cover, filled), in bytes.
pub const BAND_BUDGET: u64 = 4 << 30;

/// Options of [`NarrowBand::build`].
#[derive(Debug, Clone, Copy, Default)]
pub struct BandOptions {
    /// Half-thickness of the band around the crack. Default w, the stress band width.
    pub radius: Option<f64>,
    /// Cell size. Default [`default_voxel`].
    pub voxel: Option<f64>,
    /// Fill every block of the cover at build time (in parallel) instead of on first touch.
    /// Default false (lazy). The values are the same either way.
    pub eager: bool,
}

/// The memory the default voxel keeps the band's whole cover within: 32 MiB (about 8 million
/// nodes). Pass a voxel explicitly for a finer band.
pub const DEFAULT_BAND_BYTES: f64 = 33_554_432.0;

/// The default cell size of a band of half-thickness `radius` around the crack of `direct`:
/// half the strength field's smallest feature, clamped to [ℓ/8, w/4] (ℓ the mean low-res crack
/// edge: the refinement's target edge is about ℓ/8 and resolves nothing finer; w the stress band
/// width: the stress proxy needs a few cells across it), then coarsened so the estimated cover
/// (crack area × 2 · radius, with the duplicated block faces) stays within
/// [`DEFAULT_BAND_BYTES`].
pub fn default_voxel(direct: &StressField, radius: f64) -> f64 {
    let w = direct.width();
    let finest = direct.mean_edge() / 8.0;
    let coarsest = (0.25 * w).max(finest);
    let wanted = (0.5 * direct.strength_source().feature_size()).clamp(finest, coarsest);
    // Nodes ≈ area · 2r / h³, times (9/8)³ for the duplicated block faces, 4 bytes each.
    let bytes_per_h3 = direct.area() * 2.0 * radius * 1.43 * 4.0;
    wanted.max((bytes_per_h3 / DEFAULT_BAND_BYTES).cbrt())
}

/// The ψ values of one block's 9³ nodes, in (i, j, k) C order.
type BlockValues = Box<[f32; BLOCK_NODES]>;

/// ψ on a block-sparse grid around the crack, with direct evaluation outside it.
pub struct NarrowBand {
    direct: Arc<StressField>,
    origin: Vec3,
    voxel: f64,
    inv_voxel: f64,
    radius: f64,
    /// Blocks of the band's bounding box along x, y, z.
    top_dims: [usize; 3],
    /// Per block of the bounding box: its slot in `blocks`, or `u32::MAX` outside the cover.
    top: Vec<u32>,
    /// Per slot: the block's first cell (i, j, k).
    corners: Vec<[usize; 3]>,
    /// Per slot: the block's values, once filled.
    blocks: Vec<OnceLock<BlockValues>>,
}

impl NarrowBand {
    /// The band of ψ of `direct` around its crack: finds the cover (in parallel; the result does
    /// not depend on the thread count) and fills it now if `options.eager`, else on demand.
    /// Errors on a non-positive radius or voxel, or a cover over [`BAND_BUDGET`] bytes.
    pub fn build(direct: Arc<StressField>, options: &BandOptions) -> Result<Self, FieldError> {
        let w = direct.width();
        let radius = positive("band_radius", options.radius.unwrap_or(w))?;
        let voxel = match options.voxel {
            Some(v) => positive("voxel", v)?,
            None => default_voxel(&direct, radius),
        };
        let Aabb { lo, hi } = direct.crack().bounds();
        let origin = lo.map(|c| c - radius);
        let side = BLOCK as f64 * voxel;
        let top_dims =
            [0, 1, 2].map(|a| (((hi[a] - lo[a]) + 2.0 * radius) / side).ceil().max(1.0) as usize);
        let top_len = top_dims.iter().map(|&n| n as u64).product::<u64>();
        if top_len.saturating_mul(4) > BAND_BUDGET {
            return Err(FieldError::TooLarge {
                what: "narrow band",
                bytes: top_len.saturating_mul(4),
                budget: BAND_BUDGET,
                voxel,
            });
        }
        let half_diagonal = 0.5 * side * 3f64.sqrt();
        let reach2 = (radius + half_diagonal).powi(2);
        let block_corner = |flat: usize| {
            let bk = flat % top_dims[2];
            let bj = (flat / top_dims[2]) % top_dims[1];
            let bi = flat / (top_dims[2] * top_dims[1]);
            [bi, bj, bk].map(|b| b * BLOCK)
        };
        let near: Vec<bool> = (0..top_len as usize)
            .into_par_iter()
            .map(|flat| {
                let c = block_corner(flat);
                let centre =
                    [0, 1, 2].map(|a| origin[a] + (c[a] as f64 + 0.5 * BLOCK as f64) * voxel);
                direct.crack().closest_within(centre, reach2).is_some()
            })
            .collect();
        let count = near.iter().filter(|&&n| n).count();
        let bytes = (count * BLOCK_NODES * 4) as u64;
        if bytes > BAND_BUDGET {
            return Err(FieldError::TooLarge {
                what: "narrow band",
                bytes,
                budget: BAND_BUDGET,
                voxel,
            });
        }
        let mut top = vec![u32::MAX; top_len as usize];
        let mut corners = Vec::with_capacity(count);
        for (flat, _) in near.iter().enumerate().filter(|(_, &n)| n) {
            top[flat] = corners.len() as u32;
            corners.push(block_corner(flat));
        }
        let band = NarrowBand {
            direct,
            origin,
            voxel,
            inv_voxel: 1.0 / voxel,
            radius,
            top_dims,
            top,
            blocks: (0..corners.len()).map(|_| OnceLock::new()).collect(),
            corners,
        };
        if options.eager {
            band.fill_all();
        }
        Ok(band)
    }

    /// Fill every block of the cover that is not filled yet, in parallel.
    pub fn fill_all(&self) {
        (0..self.blocks.len()).into_par_iter().for_each(|slot| {
            self.block(slot);
        });
    }

    /// The values of block `slot`, filling it on first use.
    #[inline]
    fn block(&self, slot: usize) -> &[f32; BLOCK_NODES] {
        self.blocks[slot].get_or_init(|| self.fill(slot))
    }

    /// ψ at the nodes of block `slot`: for each node, the exact closest point among the crack
    /// triangles that can be closest to some node of the block (found once), and the strength.
    fn fill(&self, slot: usize) -> BlockValues {
        let c = self.corners[slot];
        let node = |i: usize, j: usize, k: usize| {
            [
                self.origin[0] + (c[0] + i) as f64 * self.voxel,
                self.origin[1] + (c[1] + j) as f64 * self.voxel,
                self.origin[2] + (c[2] + k) as f64 * self.voxel,
            ]
        };
        let block = Aabb {
            lo: node(0, 0, 0),
            hi: node(BLOCK, BLOCK, BLOCK),
        };
        let centre = [0, 1, 2].map(|a| 0.5 * (block.lo[a] + block.hi[a]));
        let half_diagonal = 0.5 * BLOCK as f64 * self.voxel * 3f64.sqrt();
        let crack = self.direct.crack();
        // Every node is within d(centre) + half-diagonal of the crack, so its closest triangle
        // is within that distance of the block's box (a margin covers rounding).
        let reach = crack.closest(centre).0.sqrt() + half_diagonal;
        let near = crack.triangles_near_box(&block, (reach * (1.0 + 1e-9)).powi(2));
        // Nearest to the block's box first (ties in leaf order), with that distance: a lower bound
        // for every node, so a node's scan stops at the first candidate farther than its best
        // so far.
        let mut near: Vec<(f64, [Vec3; 3], Aabb)> = near
            .into_iter()
            .map(|f| {
                let tb = crack.triangle_box(f);
                (block.box_distance2(&tb), crack.triangle(f), tb)
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        let inv_w2 = 1.0 / (self.direct.width() * self.direct.width());
        let mut values = Box::new([0.0f32; BLOCK_NODES]);
        let mut last = 0;
        for i in 0..NODES {
            for j in 0..NODES {
                for k in 0..NODES {
                    let x = node(i, j, k);
                    let dist2 = |t: usize| {
                        let tri = &near[t].1;
                        let r = sub(x, closest_point_triangle(x, tri[0], tri[1], tri[2]).0);
                        dot(r, r)
                    };
                    // Start from the previous node's closest triangle (usually this node's
                    // too), so the bounds skip most of the others.
                    let mut d2 = dist2(last);
                    for (t, (block_d2, _, tb)) in near.iter().enumerate() {
                        if *block_d2 > d2 {
                            break;
                        }
                        if t == last || tb.distance2(x) > d2 {
                            continue;
                        }
                        let e = dist2(t);
                        if e < d2 {
                            (d2, last) = (e, t);
                        }
                    }
                    let s = self.direct.strength_at(x).0;
                    values[(i * NODES + j) * NODES + k] = (s * (1.0 + d2 * inv_w2)) as f32;
                }
            }
        }
        values
    }

    /// The direct field behind the band.
    pub fn direct(&self) -> &Arc<StressField> {
        &self.direct
    }

    /// Number of blocks in the cover (filled or not).
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    /// Number of blocks filled so far.
    pub fn filled_count(&self) -> usize {
        self.blocks.iter().filter(|b| b.get().is_some()).count()
    }

    /// Bytes held now: the filled blocks' values plus the block tables.
    pub fn memory_bytes(&self) -> usize {
        self.filled_count() * BLOCK_NODES * 4
            + self.top.len() * 4
            + self.blocks.len()
                * (std::mem::size_of::<OnceLock<BlockValues>>() + std::mem::size_of::<[usize; 3]>())
    }

    /// The cell size.
    pub fn voxel(&self) -> f64 {
        self.voxel
    }

    /// The band's half-thickness.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The position of node (i, j, k) of the band's grid (node (0, 0, 0) at the origin).
    pub fn node(&self, i: usize, j: usize, k: usize) -> Vec3 {
        [
            self.origin[0] + i as f64 * self.voxel,
            self.origin[1] + j as f64 * self.voxel,
            self.origin[2] + k as f64 * self.voxel,
        ]
    }

    /// The stored values of the block containing `x` (9³ in (i, j, k) C order) and its first
    /// node (i, j, k), if that block is filled; `None` outside the cover or before the fill.
    pub fn filled_block(&self, x: Vec3) -> Option<([usize; 3], &[f32; BLOCK_NODES])> {
        let (slot, _, _) = self.locate(x)?;
        self.blocks[slot].get().map(|v| (self.corners[slot], &**v))
    }

    /// Whether `x` is served by the band (inside a covered block) rather than directly.
    pub fn covers(&self, x: Vec3) -> bool {
        self.locate(x).is_some()
    }

    /// The block slot, the cell in the block and the local coordinates of `x`.
    #[inline]
    fn locate(&self, x: Vec3) -> Option<(usize, [usize; 3], Vec3)> {
        let mut cell = [0usize; 3];
        let mut u = [0.0; 3];
        let mut block = [0usize; 3];
        for a in 0..3 {
            let t = (x[a] - self.origin[a]) * self.inv_voxel;
            if !(t >= 0.0 && t < (self.top_dims[a] * BLOCK) as f64) {
                return None;
            }
            let c = t as usize;
            u[a] = t - c as f64;
            block[a] = c / BLOCK;
            cell[a] = c % BLOCK;
        }
        let b = self.top[(block[0] * self.top_dims[1] + block[1]) * self.top_dims[2] + block[2]];
        (b != u32::MAX).then_some((b as usize, cell, u))
    }

    /// A one-line description.
    pub fn describe(&self) -> String {
        format!(
            "{}, narrow band r={:.4} voxel={:.4}: {} blocks, {:.1} MiB when filled",
            self.direct.describe(),
            self.radius,
            self.voxel,
            self.block_count(),
            (self.block_count() * BLOCK_NODES * 4) as f64 / (1 << 20) as f64
        )
    }
}

impl NarrowBand {
    /// ψ and ∇ψ at `x` (see [`SeparationField::sample`]), inlined into the bulk loop.
    #[inline(always)]
    fn sample_inline(&self, x: Vec3) -> (f64, Vec3) {
        let Some((slot, c, u)) = self.locate(x) else {
            return self.direct.sample(x);
        };
        // The cell's 8 corners lie within 91 values of its first one (one bounds check).
        const SPAN: usize = NODES * NODES + NODES + 2;
        let base = (c[0] * NODES + c[1]) * NODES + c[2];
        let v = &self.block(slot)[base..base + SPAN];
        let (psi, g) = trilinear(|di, dj, dk| v[(di * NODES + dj) * NODES + dk] as f64, u);
        (psi, g.map(|d| d * self.inv_voxel))
    }
}

impl SeparationField for NarrowBand {
    #[inline]
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        self.sample_inline(x)
    }

    fn sample_slice(&self, points: &[Vec3], psi: &mut [f64], grad: &mut [Vec3]) {
        for ((x, p), g) in points.iter().zip(psi).zip(grad) {
            (*p, *g) = self.sample_inline(*x);
        }
    }

    fn strength(&self, x: Vec3) -> f64 {
        self.direct.strength_at(x).0
    }

    fn narrow_band(&self) -> Option<&NarrowBand> {
        Some(self)
    }
}
