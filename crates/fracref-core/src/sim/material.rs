//! Material parameters of the simulator and its presets (the paper's four examples).

use super::SimError;

/// Material parameters, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Density, kg/m³.
    pub density: f64,
    /// Young's modulus, Pa.
    pub youngs: f64,
    /// Poisson's ratio, in `[0, 0.49)` (0.5 is incompressible, which the solver cannot take).
    pub poisson: f64,
    /// Tensile strength, Pa: the normal traction at which a face separates (`INFINITY`: never).
    pub strength: f64,
    /// Relative random variation of the per-face strength, in `[0, 1)`: each face's strength
    /// is scaled by a factor uniform in `[1 − j, 1 + j]`, drawn from the seed.
    pub strength_jitter: f64,
    /// Stiffness-proportional damping time, seconds (Rayleigh β).
    pub damping: f64,
    /// Deviatoric logarithmic strain beyond which the material flows plastically
    /// (`INFINITY`: purely elastic).
    pub yield_strain: f64,
    /// Fraction of the strain beyond yield turned plastic per substep, in `(0, 1]`.
    pub plastic_rate: f64,
    /// Coulomb friction coefficient against the ground, the colliders and other pieces.
    pub friction: f64,
    /// Stretch (length over rest length) along a face's normal at which the face separates
    /// whatever the stress, scaled like the strength by the face's multiplier and jitter
    /// (`INFINITY`: never). For the elastic presets this is the most an element may stretch
    /// before it breaks; for clay it is the ductility of the rim.
    pub crack_stretch: f64,
    /// Most a tet's edge may grow by plastic flow, relative to its rest length (`INFINITY`:
    /// unbounded); flow that would pass it is cut back, so a plastic element never becomes a
    /// spike.
    pub max_stretch: f64,
}

impl Material {
    /// Brittle stone or ceramic: stiff, weak in tension, almost undamped.
    pub fn brittle() -> Self {
        Material {
            density: 2000.0,
            youngs: 5.0e7,
            poisson: 0.25,
            strength: 3.0e5,
            strength_jitter: 0.3,
            damping: 2.0e-3,
            yield_strain: f64::INFINITY,
            plastic_rate: 1.0,
            friction: 0.6,
            crack_stretch: 1.1,
            max_stretch: f64::INFINITY,
        }
    }
    /// Green wood: lighter, tougher, more damped than stone.
    pub fn wood() -> Self {
        Material {
            density: 700.0,
            youngs: 1.0e7,
            poisson: 0.3,
            strength: 4.0e5,
            strength_jitter: 0.3,
            damping: 1.0e-3,
            yield_strain: f64::INFINITY,
            plastic_rate: 1.0,
            friction: 0.6,
            crack_stretch: 1.15,
            max_stretch: f64::INFINITY,
        }
    }
    /// Jello: very soft, nearly incompressible, strongly damped, tears when stretched.
    pub fn jello() -> Self {
        Material {
            density: 1000.0,
            youngs: 2.0e4,
            poisson: 0.4,
            strength: 3.0e3,
            strength_jitter: 0.2,
            damping: 2.0e-2,
            yield_strain: f64::INFINITY,
            plastic_rate: 1.0,
            friction: 0.8,
            crack_stretch: 1.6,
            max_stretch: f64::INFINITY,
        }
    }
    /// Modelling clay: soft, yields early and keeps its new shape, cracks when stretched.
    pub fn clay() -> Self {
        Material {
            density: 1800.0,
            youngs: 2.0e5,
            poisson: 0.35,
            strength: 1.0e4,
            strength_jitter: 0.3,
            damping: 2.0e-3,
            yield_strain: 0.03,
            plastic_rate: 0.5,
            friction: 0.9,
            crack_stretch: 1.35,
            max_stretch: 2.5,
        }
    }

    /// The Lamé parameters `(μ, λ)`.
    pub(super) fn lame(&self) -> (f64, f64) {
        let (e, nu) = (self.youngs, self.poisson);
        (
            e / (2.0 * (1.0 + nu)),
            e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
        )
    }

    /// Whether faces can separate at all (a finite strength).
    pub fn breakable(&self) -> bool {
        self.strength.is_finite()
    }

    /// Every parameter in range, or the first that is not.
    pub(super) fn check(&self) -> Result<(), SimError> {
        let finite = |x: f64| x.is_finite();
        // (name, value, valid, why), checked in this order.
        let rules = [
            (
                "density",
                self.density,
                self.density > 0.0 && finite(self.density),
                "must be positive",
            ),
            (
                "youngs",
                self.youngs,
                self.youngs > 0.0 && finite(self.youngs),
                "must be positive",
            ),
            (
                "poisson",
                self.poisson,
                self.poisson >= 0.0 && self.poisson < 0.49,
                "must be in [0, 0.49); nearer 0.5 the volume constraint locks",
            ),
            (
                "strength",
                self.strength,
                self.strength > 0.0,
                "must be positive (inf: unbreakable)",
            ),
            (
                "strength_jitter",
                self.strength_jitter,
                self.strength_jitter >= 0.0 && self.strength_jitter < 1.0,
                "must be in [0, 1)",
            ),
            (
                "damping",
                self.damping,
                self.damping >= 0.0 && finite(self.damping),
                "must be ≥ 0 seconds",
            ),
            (
                "yield_strain",
                self.yield_strain,
                self.yield_strain > 0.0,
                "must be positive (inf: elastic)",
            ),
            (
                "plastic_rate",
                self.plastic_rate,
                self.plastic_rate > 0.0 && self.plastic_rate <= 1.0,
                "must be in (0, 1]",
            ),
            (
                "friction",
                self.friction,
                self.friction >= 0.0 && finite(self.friction),
                "must be ≥ 0",
            ),
            (
                "crack_stretch",
                self.crack_stretch,
                self.crack_stretch > 1.0,
                "must be above 1 (inf: never by stretch)",
            ),
            (
                "max_stretch",
                self.max_stretch,
                self.max_stretch > 1.0,
                "must be above 1 (inf: unbounded flow)",
            ),
        ];
        match rules.into_iter().find(|r| !r.2) {
            Some((name, value, _, why)) => Err(SimError::BadParameter { name, value, why }),
            None => Ok(()),
        }
    }
}
