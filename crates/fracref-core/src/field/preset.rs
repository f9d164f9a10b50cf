//! Procedural strength presets: solid textures an artist picks by name and tunes with a few
//! parameters.
//!
//! Every preset computes a pattern q(x) ∈ [0, 1] (0 = the weakest material of the pattern)
//! and maps it to s = s_min + (1 − s_min) · q, so s ∈ [s_min, 1]. Shared parameters
//! ([`PresetParams`]):
//!
//! | parameter | meaning |
//! |---|---|
//! | `scale` | feature size in scene units (grain size, ring spacing, vein spacing…) |
//! | `s_min` | strength of the weakest material, in (0, 1] |
//! | `contrast` | > 0, default 1: how sharp and thin the weak features are (weak-band width ∝ 1/contrast) |
//! | `seed` | the random pattern; the same seed gives the same field |
//! | `axis` | wood: the trunk axis; marble: the normal of the vein layering |
//! | `center` | wood: a point on the trunk axis; other presets: the pattern origin |
//!
//! | preset | pattern | defaults (scale, s_min: [`PRESET_DEFAULTS`]) |
//! |---|---|---|
//! | `uniform` | constant `strength` (default 1) | — |
//! | `rock` | Worley cells of size `scale`; weak along the grain boundaries (F2 − F1 ≈ 0), band width 0.08 · scale / contrast | 0.25, 0.2 |
//! | `clay` | 5-octave fBm of period `scale` through a tanh of slope 3 · contrast | 0.5, 0.3 |
//! | `wood` | annual rings every `scale` around `axis` (weak between rings, width 0.3/contrast of a ring) times fibres: thin weak sheets, noise periods 0.3 · scale across and 12 · scale along the axis | 0.1, 0.15 |
//! | `marble` | veins every `scale` along `axis`, turbulent (fBm displacement 1.5 · scale), width 0.16 · scale / contrast | 0.3, 0.1 |
//! | `glass` | nearly uniform: s_min + (1 − s_min) · (½ + ½ tanh(1.5 · perlin(x / scale))) | 0.05, 0.9 |

use std::f64::consts::PI;
use std::sync::Arc;

use super::noise::{fbm, perlin, seed_offset, worley};
use super::{check_s_min, positive, FieldError, StrengthField, Uniform};
use crate::mesh::vec3::{add, cross, dot, norm, scale, sub, Vec3};

/// The preset names, in the order documentation lists them.
pub const PRESETS: [&str; 6] = ["uniform", "rock", "clay", "wood", "marble", "glass"];

/// The one definition of each pattern preset's defaults: `(name, scale, s_min, feature)`, where
/// `feature` is the feature size in mean low-res crack edges ℓ that `fracref refine` uses when
/// no scale is given (features of the order of the crack's resolution are what the refined
/// crack can follow; a grain of the object's size leaves the coarse crack as it is).
pub const PRESET_DEFAULTS: [(&str, f64, f64, f64); 5] = [
    ("rock", 0.25, 0.2, 2.0),
    ("clay", 0.5, 0.3, 3.0),
    ("wood", 0.1, 0.15, 1.0),
    ("marble", 0.3, 0.1, 2.0),
    ("glass", 0.05, 0.9, 0.5),
];

/// Parameters of a preset; `None` means the preset's default (see the module table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PresetParams {
    /// Feature size in scene units.
    pub scale: Option<f64>,
    /// Strength of the weakest material, in (0, 1].
    pub s_min: Option<f64>,
    /// Sharpness of the weak features, > 0. Default 1.
    pub contrast: f64,
    /// Seed of the random pattern. Default 0.
    pub seed: u64,
    /// Wood: trunk axis (default +z); marble: vein-layer normal (default +x). Normalised.
    pub axis: Option<Vec3>,
    /// Wood: a point on the trunk axis; others: pattern origin. Default the origin.
    pub center: Vec3,
    /// `uniform` only: the constant strength, in (0, 1]. Default 1.
    pub strength: Option<f64>,
}

impl Default for PresetParams {
    fn default() -> Self {
        Self {
            scale: None,
            s_min: None,
            contrast: 1.0,
            seed: 0,
            axis: None,
            center: [0.0; 3],
            strength: None,
        }
    }
}

/// The preset `name` with `params`. Errors name the bad parameter and its valid range.
pub fn preset(name: &str, params: &PresetParams) -> Result<Arc<dyn StrengthField>, FieldError> {
    if name == "uniform" {
        let strength = check_s_min("strength", params.strength.unwrap_or(1.0))?;
        return Ok(Arc::new(Uniform { strength }));
    }
    let Some(&(_, scale_0, s_min_0, _)) = PRESET_DEFAULTS.iter().find(|d| d.0 == name) else {
        return Err(FieldError::UnknownPreset {
            name: name.to_string(),
        });
    };
    let defaults = (scale_0, s_min_0);
    let p = Pattern {
        scale: positive("scale", params.scale.unwrap_or(defaults.0))?,
        s_min: check_s_min("s_min", params.s_min.unwrap_or(defaults.1))?,
        contrast: positive("contrast", params.contrast)?,
        seed: params.seed,
        center: params.center,
        offset: seed_offset(params.seed),
    };
    if let Some(k) = (0..3).find(|&k| !p.center[k].is_finite()) {
        return Err(FieldError::Parameter {
            name: "center",
            value: p.center[k],
            why: "must be finite",
        });
    }
    let axis = |default: Vec3| -> Result<Vec3, FieldError> {
        let a = params.axis.unwrap_or(default);
        let n = norm(a);
        if n.is_finite() && n > 0.0 {
            Ok(scale(a, 1.0 / n))
        } else {
            Err(FieldError::Parameter {
                name: "axis",
                value: n,
                why: "the axis must be a finite non-zero vector",
            })
        }
    };
    Ok(match name {
        "rock" => Arc::new(Rock(p)),
        "clay" => Arc::new(Clay(p)),
        "wood" => Arc::new(Wood::new(p, axis([0.0, 0.0, 1.0])?)),
        "marble" => Arc::new(Marble {
            p,
            normal: axis([1.0, 0.0, 0.0])?,
        }),
        _ => Arc::new(Glass(p)),
    })
}

/// The parameters every pattern shares, checked.
#[derive(Debug, Clone, Copy)]
struct Pattern {
    scale: f64,
    s_min: f64,
    contrast: f64,
    seed: u64,
    center: Vec3,
    offset: Vec3,
}

impl Pattern {
    /// Pattern coordinates: (x − center) / scale + the seed's offset.
    fn local(&self, x: Vec3) -> Vec3 {
        add(scale(sub(x, self.center), 1.0 / self.scale), self.offset)
    }

    /// s = s_min + (1 − s_min) q and its gradient, from q and ∇q.
    fn map(&self, q: f64, dq: Vec3) -> (f64, Vec3) {
        let k = 1.0 - self.s_min;
        (self.s_min + k * q, scale(dq, k))
    }

    fn describe(&self, name: &str) -> String {
        format!(
            "{name}(scale={}, s_min={}, contrast={}, seed={})",
            self.scale, self.s_min, self.contrast, self.seed
        )
    }
}

/// A Gaussian dip: w = exp(−(v/σ)²) and dw/dv.
#[inline]
fn dip(v: f64, sigma: f64) -> (f64, f64) {
    let w = (-(v / sigma) * (v / sigma)).exp();
    (w, -2.0 * v / (sigma * sigma) * w)
}

/// Rock: Worley grains, weak along the boundaries between grains.
struct Rock(Pattern);

impl StrengthField for Rock {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        let p = &self.0;
        let (f1, f2, g1, g2) = worley(p.local(x), p.seed);
        let gap = f2 - f1;
        let (w, dw) = dip(gap, 0.08 / p.contrast);
        let dgap = scale(sub(g2, g1), 1.0 / p.scale);
        p.map(1.0 - w, scale(dgap, -dw))
    }
    fn s_min(&self) -> f64 {
        self.0.s_min
    }
    fn feature_size(&self) -> f64 {
        0.08 * self.0.scale / self.0.contrast
    }
    fn describe(&self) -> String {
        self.0.describe("rock")
    }
}

/// Clay: smooth fBm blotches.
struct Clay(Pattern);

impl StrengthField for Clay {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        let p = &self.0;
        let (n, dn) = fbm(p.local(x), 5, p.seed);
        let k = 3.0 * p.contrast;
        let t = (k * n).tanh();
        let dq = 0.5 * k * (1.0 - t * t) / p.scale;
        p.map(0.5 + 0.5 * t, scale(dn, dq))
    }
    fn s_min(&self) -> f64 {
        self.0.s_min
    }
    fn feature_size(&self) -> f64 {
        self.0.scale / (8.0 * self.0.contrast)
    }
    fn describe(&self) -> String {
        self.0.describe("clay")
    }
}

/// Wood: rings around an axis and fibres along it.
struct Wood {
    p: Pattern,
    /// Orthonormal frame: e1, e2 across the axis, `axis` along it.
    e1: Vec3,
    e2: Vec3,
    axis: Vec3,
}

impl Wood {
    fn new(p: Pattern, axis: Vec3) -> Self {
        let helper = if axis[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let e1 = cross(axis, helper);
        let e1 = scale(e1, 1.0 / norm(e1));
        let e2 = cross(axis, e1);
        Wood { p, e1, e2, axis }
    }

    /// Noise in the wood frame with per-direction periods (across, along the axis), and its
    /// gradient in scene coordinates.
    fn stretched(&self, y: Vec3, across: f64, along: f64, seed: u64) -> (f64, Vec3) {
        let o = self.p.offset;
        let q = [
            dot(y, self.e1) / across + o[0],
            dot(y, self.e2) / across + o[1],
            dot(y, self.axis) / along + o[2],
        ];
        let (n, g) = perlin(q, seed);
        let grad = add(
            add(scale(self.e1, g[0] / across), scale(self.e2, g[1] / across)),
            scale(self.axis, g[2] / along),
        );
        (n, grad)
    }
}

impl StrengthField for Wood {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        let p = &self.p;
        let y = sub(x, p.center);
        let perp = sub(y, scale(self.axis, dot(y, self.axis)));
        let r = norm(perp);
        // Ring phase: radius in ring spacings, wobbled by a slow noise so rings are not circles.
        let (wob, dwob) = self.stretched(y, 2.0 * p.scale, 16.0 * p.scale, p.seed);
        let phase = r / p.scale + 0.15 * wob;
        let dr = if r > 0.0 {
            scale(perp, 1.0 / (r * p.scale))
        } else {
            [0.0; 3]
        };
        let dphase = add(dr, scale(dwob, 0.15));
        let sr = (PI * phase).sin();
        let (wr, dwr_dv) = dip(sr * sr, 0.3 / p.contrast);
        let dwr = scale(dphase, dwr_dv * PI * (2.0 * PI * phase).sin());
        // Fibres: the zero set of a noise stretched along the axis (periods 0.3 and 12 scales).
        let (nf, dnf) = self.stretched(y, 0.3 * p.scale, 12.0 * p.scale, p.seed ^ 0xF1B3E);
        let (wf, dwf_dn) = dip(nf, 0.2 / p.contrast);
        let dwf = scale(dnf, dwf_dn);
        // q = (1 − wr)(1 − 0.8 wf): weak at ring boundaries and on fibres.
        let (a, b) = (1.0 - wr, 1.0 - 0.8 * wf);
        let dq = add(scale(dwr, -b), scale(dwf, -0.8 * a));
        p.map(a * b, dq)
    }
    fn s_min(&self) -> f64 {
        self.p.s_min
    }
    fn feature_size(&self) -> f64 {
        0.3 * self.p.scale * 0.2 / self.p.contrast
    }
    fn describe(&self) -> String {
        format!("{}, axis={:?}", self.p.describe("wood"), self.axis)
    }
}

/// Marble: thin turbulent weak veins.
struct Marble {
    p: Pattern,
    normal: Vec3,
}

impl StrengthField for Marble {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        let p = &self.p;
        let (n, dn) = fbm(p.local(x), 4, p.seed);
        let t = dot(sub(x, p.center), self.normal) / p.scale + 1.5 * n;
        let dt = add(scale(self.normal, 1.0 / p.scale), scale(dn, 1.5 / p.scale));
        let v = (PI * t).sin();
        let (w, dw) = dip(v, 0.16 * PI / p.contrast);
        p.map(1.0 - w, scale(dt, -dw * PI * (PI * t).cos()))
    }
    fn s_min(&self) -> f64 {
        self.p.s_min
    }
    fn feature_size(&self) -> f64 {
        0.16 * self.p.scale / self.p.contrast
    }
    fn describe(&self) -> String {
        format!("{}, axis={:?}", self.p.describe("marble"), self.normal)
    }
}

/// Glass: nearly uniform, with a faint fine noise.
struct Glass(Pattern);

impl StrengthField for Glass {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        let p = &self.0;
        let (n, dn) = perlin(p.local(x), p.seed);
        let t = (1.5 * p.contrast * n).tanh();
        let dq = 0.5 * 1.5 * p.contrast * (1.0 - t * t) / p.scale;
        p.map(0.5 + 0.5 * t, scale(dn, dq))
    }
    fn s_min(&self) -> f64 {
        self.0.s_min
    }
    fn feature_size(&self) -> f64 {
        self.0.scale / 2.0
    }
    fn describe(&self) -> String {
        self.0.describe("glass")
    }
}
