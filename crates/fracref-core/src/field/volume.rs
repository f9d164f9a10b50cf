//! A strength volume: a 3-D array of values (a CT scan, a painted density) on a regular grid.
//!
//! The raw values are mapped to strength at the nodes, `s = s_min + (1 − s_min) · clamp((v −
//! lo) / (hi − lo), 0, 1)` (reversed when `invert`: high values weak), then interpolated
//! trilinearly, so the gradient is the exact gradient of the interpolant.
//!
//! Outside the grid box ([`Outside`]): either the value of the nearest point of the box
//! (`Clamp`, continuous; the default) or a constant strength (`Constant`).

use super::grid::Grid;
use super::{check_s_min, positive, FieldError, StrengthField};
use crate::mesh::Vec3;

/// What a volume returns outside its grid box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outside {
    /// The value at the nearest point of the box (continuous; zero gradient across the box).
    Clamp,
    /// A constant strength in (0, 1] (1 = strong: the volume's outside does not attract cracks).
    Constant(f64),
}

/// Where a volume sits and how its raw values map to strength.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeOptions {
    /// Position of sample (0, 0, 0).
    pub origin: Vec3,
    /// Sample spacing along x, y, z (> 0).
    pub spacing: Vec3,
    /// `[lo, hi]`: raw values mapped to the weakest (s_min) and the strongest (1) material.
    pub value_range: [f64; 2],
    /// The weakest strength, in (0, 1].
    pub s_min: f64,
    /// High values weak instead of strong.
    pub invert: bool,
    /// The rule outside the grid box.
    pub outside: Outside,
}

/// A volume strength field.
#[derive(Debug, Clone)]
pub struct Volume {
    grid: Grid,
    s_min: f64,
    outside: Outside,
}

impl Volume {
    /// Build from raw `values` (nx · ny · nz, C order of an `(nx, ny, nz)` array, `i` along x)
    /// at nodes `origin + (i, j, k) ⊙ spacing`, mapping `value_range = [lo, hi]` to
    /// [s_min, 1] (to [1, s_min] when `invert`).
    ///
    /// Errors: fewer than 2 nodes along an axis, a length that is not nx · ny · nz, a
    /// non-finite value (its flat index), non-positive spacing, `lo ≥ hi`, s_min ∉ (0, 1].
    pub fn new(
        values: &[f64],
        dims: [usize; 3],
        options: &VolumeOptions,
    ) -> Result<Self, FieldError> {
        let VolumeOptions {
            origin,
            spacing,
            value_range,
            s_min,
            invert,
            outside,
        } = *options;
        if dims.iter().any(|&n| n < 2) {
            return Err(FieldError::Shape {
                what: "volume",
                why: format!("has shape {dims:?}; it needs at least 2 samples along each axis"),
            });
        }
        if values.len() != dims[0] * dims[1] * dims[2] {
            return Err(FieldError::Shape {
                what: "volume",
                why: format!(
                    "has {} values, not {:?} = {}",
                    values.len(),
                    dims,
                    dims[0] * dims[1] * dims[2]
                ),
            });
        }
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(FieldError::NotFinite {
                what: "volume",
                index,
            });
        }
        for (name, v) in [("spacing", spacing), ("origin", origin)] {
            for x in v {
                if name == "spacing" {
                    positive("spacing", x)?;
                } else if !x.is_finite() {
                    return Err(FieldError::Parameter {
                        name: "origin",
                        value: x,
                        why: "must be finite",
                    });
                }
            }
        }
        let [lo, hi] = value_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(FieldError::Parameter {
                name: "value_range",
                value: hi - lo,
                why: "needs finite lo < hi (the raw values mapped to the weakest and the strongest material)",
            });
        }
        let s_min = check_s_min("s_min", s_min)?;
        if let Outside::Constant(s) = outside {
            check_s_min("outside", s)?;
        }
        let mapped = values
            .iter()
            .map(|&v| {
                let q = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
                let q = if invert { 1.0 - q } else { q };
                s_min + (1.0 - s_min) * q
            })
            .collect();
        Ok(Volume {
            grid: Grid {
                origin,
                spacing,
                dims,
                values: mapped,
            },
            s_min,
            outside,
        })
    }

    /// The grid of strength values (after mapping).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
}

impl StrengthField for Volume {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        match self.outside {
            Outside::Constant(s) if !self.grid.contains(x) => (s, [0.0; 3]),
            _ => self.grid.trilinear_clamped(x),
        }
    }
    fn s_min(&self) -> f64 {
        match self.outside {
            Outside::Constant(s) => self.s_min.min(s),
            Outside::Clamp => self.s_min,
        }
    }
    fn feature_size(&self) -> f64 {
        self.grid
            .spacing
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min)
    }
    fn describe(&self) -> String {
        format!(
            "volume({}×{}×{} at {:?}, spacing {:?})",
            self.grid.dims[0],
            self.grid.dims[1],
            self.grid.dims[2],
            self.grid.origin,
            self.grid.spacing
        )
    }
}
