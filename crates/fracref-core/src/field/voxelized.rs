//! Strength from a closed triangle mesh: weak (or strong) inside it, with a smooth transition.
//!
//! The mesh is voxelized once into a signed-distance grid φ (negative inside): the sign by ray
//! parity along x through every grid row (the crossings of [`crate::mesh::inside`], whose tie
//! rule counts a ray through a shared edge or vertex once, so closed meshes need not be in
//! general position), the magnitude as the exact distance to the mesh
//! through a [`TriangleBvh`], clamped beyond the transition. s then follows φ through a
//! smooth step of width `width` centred on the surface, and the gradient is that of the
//! trilinear interpolant of φ.
//!
//! The same grid serves the exterior surface E of the stress proxy ([`Exterior`]: s = 1
//! outside E).

use rayon::prelude::*;

use super::grid::Grid;
use super::{check_mesh, check_s_min, positive, smoothstep, FieldError, StrengthField};
use crate::mesh::bvh::{Aabb, TriangleBvh};
use crate::mesh::inside::vertical_crossing;
use crate::mesh::vec3::{bounding_box, cross, sub, Vec3};

/// Largest signed-distance grid built by default (nodes); a finer `voxel` may be asked for.
pub const DEFAULT_MAX_NODES: f64 = 2_097_152.0; // 128³
/// Memory budget of one grid, in bytes.
pub const GRID_BUDGET: u64 = 2 << 30;

/// Signed distance to a closed mesh on a grid of spacing `voxel` covering the mesh's bounding
/// box plus `pad`; magnitudes beyond `cutoff` are clamped to `cutoff`.
///
/// `vertices`: #V × 3; `faces`: #F × 3, a closed mesh (orientation does not matter: the sign
/// comes from parity). Errors on an empty or malformed mesh and on a grid over the budget.
pub fn signed_distance_grid(
    what: &'static str,
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    voxel: f64,
    pad: f64,
    cutoff: f64,
) -> Result<Grid, FieldError> {
    check_mesh(what, vertices, faces, "give a closed triangle mesh")?;
    let used: Vec<Vec3> = faces
        .iter()
        .flatten()
        .map(|&v| vertices[v as usize])
        .collect();
    let (lo, hi) = bounding_box(&used).expect("non-empty");
    let origin = [lo[0] - pad, lo[1] - pad, lo[2] - pad];
    let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a] + 2.0 * pad) / voxel).ceil() as usize + 1);
    let nodes = dims.iter().map(|&n| n as u64).product::<u64>();
    if nodes.saturating_mul(9) > GRID_BUDGET {
        return Err(FieldError::TooLarge {
            what,
            bytes: nodes.saturating_mul(9),
            budget: GRID_BUDGET,
            voxel,
        });
    }
    let spacing = [voxel; 3];
    let (ny, nz) = (dims[1], dims[2]);
    let row_y = |j: usize| origin[1] + j as f64 * voxel;
    let row_z = |k: usize| origin[2] + k as f64 * voxel;

    // Ray parity along +x: the x of every crossing of every row (j, k).
    let mut crossings: Vec<Vec<f64>> = vec![Vec::new(); ny * nz];
    for f in faces {
        let p = f.map(|v| vertices[v as usize]);
        // The rays run along +x: in coordinates (y, z, x) they are the vertical lines of the
        // one inside test, whose tie rule counts a ray through an edge or a vertex once.
        let t = p.map(|v| [v[1], v[2], v[0]]);
        if cross(sub(t[1], t[0]), sub(t[2], t[0]))[2] == 0.0 {
            continue; // edge-on to the rays: crosses none of them
        }
        let q = p.map(|v| [v[1], v[2]]);
        // Candidate rows: the projected bounding box, one row wider on each side so rounding
        // never drops a row; the edge functions decide.
        let range = |c: usize, a: usize, n: usize| {
            let lo = q.iter().map(|v| v[c]).fold(f64::INFINITY, f64::min);
            let hi = q.iter().map(|v| v[c]).fold(f64::NEG_INFINITY, f64::max);
            let first = ((lo - origin[a]) / voxel).floor() - 1.0;
            let last = ((hi - origin[a]) / voxel).ceil() + 1.0;
            (first.max(0.0) as usize, (last.max(0.0) as usize).min(n - 1))
        };
        let (lo_j, hi_j) = range(0, 1, ny);
        let (lo_k, hi_k) = range(1, 2, nz);
        for j in lo_j..=hi_j {
            for k in lo_k..=hi_k {
                if let Some(x) = vertical_crossing(t, [row_y(j), row_z(k), 0.0]) {
                    crossings[j * nz + k].push(x);
                }
            }
        }
    }
    crossings
        .par_iter_mut()
        .for_each(|c| c.sort_unstable_by(f64::total_cmp));

    // Distances by tiles of TILE³ nodes: a tile with no triangle within the cutoff of its box
    // (most of them, away from the surface) is at the cutoff without a query per node.
    const TILE: usize = 8;
    let bvh = TriangleBvh::build(vertices, faces);
    let cutoff2 = cutoff * cutoff;
    let tiles = dims.map(|n| n.div_ceil(TILE));
    let tile_d2: Vec<Vec<f64>> = (0..tiles[0] * tiles[1] * tiles[2])
        .into_par_iter()
        .map(|t| {
            let (ti, tj, tk) = (
                t / (tiles[1] * tiles[2]),
                (t / tiles[2]) % tiles[1],
                t % tiles[2],
            );
            let first = [ti, tj, tk].map(|b| b * TILE);
            let last = [0, 1, 2].map(|a| (first[a] + TILE).min(dims[a]) - 1);
            let node = |c: [usize; 3]| [0, 1, 2].map(|a| origin[a] + c[a] as f64 * voxel);
            let n = (last[0] - first[0] + 1) * (last[1] - first[1] + 1) * (last[2] - first[2] + 1);
            let tile = Aabb {
                lo: node(first),
                hi: node(last),
            };
            if !bvh.any_near_box(&tile, cutoff2) {
                return vec![f64::INFINITY; n];
            }
            let mut out = Vec::with_capacity(n);
            for i in first[0]..=last[0] {
                for j in first[1]..=last[1] {
                    for k in first[2]..=last[2] {
                        let d2 = bvh.closest_within(node([i, j, k]), cutoff2);
                        out.push(d2.map_or(f64::INFINITY, |(d2, _, _)| d2));
                    }
                }
            }
            out
        })
        .collect();
    let mut values = vec![0.0; nodes as usize];
    values
        .par_chunks_mut(ny * nz)
        .enumerate()
        .for_each(|(i, slab)| {
            let x = origin[0] + i as f64 * voxel;
            let ti = i / TILE;
            for j in 0..ny {
                for k in 0..nz {
                    let row = &crossings[j * nz + k];
                    let inside = row.partition_point(|&c| c < x) % 2 == 1;
                    let (tj, tk) = (j / TILE, k / TILE);
                    let t = (ti * tiles[1] + tj) * tiles[2] + tk;
                    let ext = [0, 1, 2].map(|a| {
                        (([ti, tj, tk][a] + 1) * TILE).min(dims[a]) - [ti, tj, tk][a] * TILE
                    });
                    let local =
                        ((i - ti * TILE) * ext[1] + (j - tj * TILE)) * ext[2] + (k - tk * TILE);
                    let d2 = tile_d2[t][local];
                    let d = if d2.is_finite() { d2.sqrt() } else { cutoff };
                    slab[j * nz + k] = if inside { -d } else { d };
                }
            }
        });
    Ok(Grid {
        origin,
        spacing,
        dims,
        values,
    })
}

/// The default voxel of a mesh grid: a third of the transition width, coarsened so the grid
/// stays within [`DEFAULT_MAX_NODES`].
fn default_voxel(vertices: &[Vec3], faces: &[[u32; 3]], width: f64, pad_widths: f64) -> f64 {
    let used: Vec<Vec3> = faces
        .iter()
        .flatten()
        .map(|&v| vertices[v as usize])
        .collect();
    let Some((lo, hi)) = bounding_box(&used) else {
        return width;
    };
    let volume: f64 = (0..3)
        .map(|a| hi[a] - lo[a] + 2.0 * pad_widths * width)
        .product();
    (width / 3.0).max((volume / DEFAULT_MAX_NODES).cbrt())
}

/// Weak (or strong) inside a closed mesh.
#[derive(Debug, Clone)]
pub struct Voxelized {
    phi: Grid,
    inside: f64,
    outside: f64,
    width: f64,
}

impl Voxelized {
    /// Strength `inside` deep inside the closed mesh (`vertices` #V × 3, `faces` #F × 3),
    /// `outside` far outside, blending smoothly over `width` centred on the surface. `voxel`:
    /// the grid spacing (default `width / 3`, coarsened to at most 128³ nodes).
    pub fn new(
        vertices: &[Vec3],
        faces: &[[u32; 3]],
        inside: f64,
        outside: f64,
        width: f64,
        voxel: Option<f64>,
    ) -> Result<Self, FieldError> {
        let inside = check_s_min("inside", inside)?;
        let outside = check_s_min("outside", outside)?;
        let width = positive("width", width)?;
        check_mesh("mesh", vertices, faces, "give a closed triangle mesh")?;
        let voxel = match voxel {
            Some(v) => positive("voxel", v)?,
            None => default_voxel(vertices, faces, width, 1.0),
        };
        let cutoff = 0.5 * width + 2.0 * voxel;
        let phi = signed_distance_grid("mesh", vertices, faces, voxel, cutoff + voxel, cutoff)?;
        Ok(Voxelized {
            phi,
            inside,
            outside,
            width,
        })
    }

    /// The signed-distance grid (negative inside).
    pub fn signed_distance(&self) -> &Grid {
        &self.phi
    }
}

impl StrengthField for Voxelized {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        if !self.phi.contains(x) {
            return (self.outside, [0.0; 3]);
        }
        let (phi, dphi) = self.phi.trilinear_clamped(x);
        let (t, dt) = smoothstep(phi / self.width + 0.5);
        let k = (self.outside - self.inside) * dt / self.width;
        (
            self.inside + (self.outside - self.inside) * t,
            [k * dphi[0], k * dphi[1], k * dphi[2]],
        )
    }
    fn s_min(&self) -> f64 {
        self.inside.min(self.outside)
    }
    fn feature_size(&self) -> f64 {
        self.width
    }
    fn describe(&self) -> String {
        format!(
            "voxelized(inside={}, outside={}, width={}, voxel={})",
            self.inside, self.outside, self.width, self.phi.spacing[0]
        )
    }
}

/// The exterior surface E of the stress proxy: s = 1 outside E (`DESIGN.md` §3), blended
/// over `width` outside the surface so the field stays continuous; inside E, s is untouched.
#[derive(Debug, Clone)]
pub struct Exterior {
    phi: Grid,
    width: f64,
}

impl Exterior {
    /// Voxelize E (`vertices` #V × 3, `faces` #F × 3, closed). `width`: the blend to s = 1
    /// outside E; `voxel`: grid spacing (default `width / 3`, coarsened to at most 128³ nodes).
    pub fn new(
        vertices: &[Vec3],
        faces: &[[u32; 3]],
        width: f64,
        voxel: Option<f64>,
    ) -> Result<Self, FieldError> {
        let width = positive("surface_width", width)?;
        check_mesh(
            "surface",
            vertices,
            faces,
            "give the closed exterior surface E, or none",
        )?;
        let voxel = match voxel {
            Some(v) => positive("surface_voxel", v)?,
            None => default_voxel(vertices, faces, width, 1.0),
        };
        let cutoff = width + 2.0 * voxel;
        let phi = signed_distance_grid("surface", vertices, faces, voxel, cutoff + voxel, cutoff)?;
        Ok(Exterior { phi, width })
    }

    /// s and ∇s adjusted for E: `s + (1 − s) · h(φ)`, h the smooth step from 0 on E to 1 at
    /// `width` outside.
    #[inline]
    pub fn apply(&self, x: Vec3, s: f64, ds: Vec3) -> (f64, Vec3) {
        if !self.phi.contains(x) {
            return (1.0, [0.0; 3]);
        }
        let (phi, dphi) = self.phi.trilinear_clamped(x);
        if phi <= 0.0 {
            return (s, ds);
        }
        let (h, dh) = smoothstep(phi / self.width);
        let k = (1.0 - s) * dh / self.width;
        (
            s + (1.0 - s) * h,
            [0, 1, 2].map(|a| (1.0 - h) * ds[a] + k * dphi[a]),
        )
    }
}
