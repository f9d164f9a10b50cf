//! Stage ②: the separation field ψ(x) = s(x) · (1 + (d(x)/w)²) (`DESIGN.md` §3).
//!
//! [`SeparationField`] is the contract the refinement stage samples; strength fields, the
//! stress proxy and the narrow-band sampler implement it.

use crate::mesh::Vec3;

/// A separation field ψ > 0 over material space, with its gradient and the strength behind it.
///
/// Implementations are immutable once built and sampled from many threads at once.
/// [`Uniform`] is the simplest one: constant ψ, so the flow is pure area minimisation.
pub trait SeparationField: Send + Sync {
    /// ψ(x) and ∇ψ(x) at material point `x`. The gradient is the exact gradient of the values
    /// this method returns (of the interpolant, for sampled fields), so finite differences of
    /// `sample` agree with it.
    fn sample(&self, x: Vec3) -> (f64, Vec3);

    /// The material strength s(x) ∈ [s_min, 1] alone (low = weak = easier to break), used to
    /// report how weak the material along a crack is.
    fn strength(&self, x: Vec3) -> f64;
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
}
