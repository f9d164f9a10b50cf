//! ψ precomputed on a sparse narrow band around the low-res crack, for fast sampling.
//!
//! Material space is tiled by blocks of 8 × 8 × 8 cells of side `voxel`. A block is allocated
//! when its centre lies within `radius` + its half-diagonal of the crack, so every point within
//! `radius` of the crack is in an allocated block and memory follows the crack's area, not its
//! bounding box's volume (the only dense part is a table of one `u32` per block of the band's
//! bounding box). Each block stores ψ at its own 9 × 9 × 9 nodes (shared faces are duplicated,
//! so a lookup touches one block), computed exactly by [`StressField`].
//!
//! **Sampling rule.** A point inside an allocated block gets the trilinear interpolant of the
//! block's nodes and the exact gradient of that interpolant (so finite differences of the
//! returned values agree with the returned gradient). Any other point (farther than `radius`
//! from the crack, roughly) gets the direct evaluation of the same ψ. The two agree to the
//! interpolation error at the band's edge; the refined crack lives well inside the band.

use std::sync::Arc;

use rayon::prelude::*;

use super::grid::trilinear;
use super::stress::StressField;
use super::{positive, FieldError, SeparationField};
use crate::mesh::Vec3;

/// Cells per block side.
pub const BLOCK: usize = 8;
const NODES: usize = BLOCK + 1;
const BLOCK_NODES: usize = NODES * NODES * NODES;
/// Memory budget of one band, in bytes.
pub const BAND_BUDGET: u64 = 4 << 30;

/// Options of [`NarrowBand::build`].
#[derive(Debug, Clone, Copy, Default)]
pub struct BandOptions {
    /// Half-thickness of the band around the crack. Default w, the stress band width.
    pub radius: Option<f64>,
    /// Cell size. Default min(w / 4, half the strength field's smallest feature), coarsened
    /// so the band's estimated size (crack area × 2 · radius, in blocks) stays within
    /// [`DEFAULT_BAND_BYTES`].
    pub voxel: Option<f64>,
}

/// The memory the default voxel aims to stay within: 32 MiB (about 4 million nodes, a few
/// seconds to fill on two cores). Pass a voxel explicitly for a finer band.
pub const DEFAULT_BAND_BYTES: f64 = 33_554_432.0;

/// ψ on a block-sparse grid around the crack, with direct evaluation outside it.
pub struct NarrowBand {
    direct: Arc<StressField>,
    origin: Vec3,
    voxel: f64,
    inv_voxel: f64,
    radius: f64,
    /// Blocks of the band's bounding box along x, y, z.
    top_dims: [usize; 3],
    /// Per block of the bounding box: its index in `values` / BLOCK_NODES, or `u32::MAX`.
    top: Vec<u32>,
    /// ψ at the nodes of every allocated block, block after block, each in (i, j, k) C order.
    values: Vec<f32>,
}

impl NarrowBand {
    /// Precompute ψ of `direct` around its crack (in parallel; the result does not depend on
    /// the thread count). Errors on a non-positive radius or voxel, or a band over
    /// [`BAND_BUDGET`] bytes.
    pub fn build(direct: Arc<StressField>, options: &BandOptions) -> Result<Self, FieldError> {
        let w = direct.width();
        let radius = positive("band_radius", options.radius.unwrap_or(w))?;
        let voxel = match options.voxel {
            Some(v) => positive("voxel", v)?,
            None => {
                let wanted = (0.25 * w).min(0.5 * direct.strength_source().feature_size());
                // Nodes ≈ area · 2r / h³, times (9/8)³ for the duplicated block faces.
                let bytes_per_h3 = direct.area() * 2.0 * radius * 1.43 * 4.0;
                wanted.max((bytes_per_h3 / DEFAULT_BAND_BYTES).cbrt())
            }
        };
        let (lo, hi) = direct.crack().bounds();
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
        let mut values = vec![0.0f32; count * BLOCK_NODES];
        values
            .par_chunks_mut(BLOCK_NODES)
            .zip(corners.par_iter())
            .for_each(|(block, c)| {
                for i in 0..NODES {
                    for j in 0..NODES {
                        for k in 0..NODES {
                            let x = [
                                origin[0] + (c[0] + i) as f64 * voxel,
                                origin[1] + (c[1] + j) as f64 * voxel,
                                origin[2] + (c[2] + k) as f64 * voxel,
                            ];
                            block[(i * NODES + j) * NODES + k] = direct.sample(x).0 as f32;
                        }
                    }
                }
            });
        Ok(NarrowBand {
            direct,
            origin,
            voxel,
            inv_voxel: 1.0 / voxel,
            radius,
            top_dims,
            top,
            values,
        })
    }

    /// The direct field behind the band.
    pub fn direct(&self) -> &Arc<StressField> {
        &self.direct
    }

    /// Number of allocated blocks.
    pub fn block_count(&self) -> usize {
        self.values.len() / BLOCK_NODES
    }

    /// Bytes held: the block values plus the block table.
    pub fn memory_bytes(&self) -> usize {
        self.values.len() * 4 + self.top.len() * 4
    }

    /// The cell size.
    pub fn voxel(&self) -> f64 {
        self.voxel
    }

    /// The band's half-thickness.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Whether `x` is served by the band (inside an allocated block) rather than directly.
    pub fn covers(&self, x: Vec3) -> bool {
        self.locate(x).is_some()
    }

    /// The block base offset, the cell in the block and the local coordinates of `x`.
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
        (b != u32::MAX).then(|| (b as usize * BLOCK_NODES, cell, u))
    }

    /// A one-line description.
    pub fn describe(&self) -> String {
        format!(
            "{}, narrow band r={:.4} voxel={:.4}: {} blocks, {:.1} MiB",
            self.direct.describe(),
            self.radius,
            self.voxel,
            self.block_count(),
            self.memory_bytes() as f64 / (1 << 20) as f64
        )
    }
}

impl SeparationField for NarrowBand {
    #[inline]
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        let Some((base, c, u)) = self.locate(x) else {
            return self.direct.sample(x);
        };
        let v = &self.values[base..base + BLOCK_NODES];
        let (psi, g) = trilinear(
            |di, dj, dk| v[((c[0] + di) * NODES + c[1] + dj) * NODES + c[2] + dk] as f64,
            u,
        );
        (psi, g.map(|d| d * self.inv_voxel))
    }

    fn strength(&self, x: Vec3) -> f64 {
        self.direct.strength_at(x).0
    }
}
