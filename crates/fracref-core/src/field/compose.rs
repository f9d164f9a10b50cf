//! Composition of strength fields, so an artist can put a weak vein into rock.
//!
//! Every operation keeps s ∈ [s_min, 1] with s_min > 0: `Min` and `Max` pick one input (the
//! gradient is that input's; ties go to the first), `Multiply` multiplies (s_min is the product
//! of the inputs' s_min), `Blend` is a weighted mean with non-negative weights normalised to
//! sum 1.

use std::sync::Arc;

use super::{FieldError, StrengthField};
use crate::mesh::Vec3;

/// How [`Compose`] combines its inputs.
#[derive(Debug, Clone, PartialEq)]
pub enum ComposeOp {
    /// The weakest input at each point.
    Min,
    /// The strongest input at each point.
    Max,
    /// The product of the inputs.
    Multiply,
    /// Σ wᵢ sᵢ with the weights normalised to sum 1.
    Blend(Vec<f64>),
}

/// A combination of strength fields.
pub struct Compose {
    inputs: Vec<Arc<dyn StrengthField>>,
    op: ComposeOp,
}

impl Compose {
    /// Combine `inputs` (at least one) with `op`. `Blend` needs one finite weight ≥ 0 per input,
    /// not all zero.
    pub fn new(inputs: Vec<Arc<dyn StrengthField>>, op: ComposeOp) -> Result<Self, FieldError> {
        if inputs.is_empty() {
            return Err(FieldError::Compose(
                "nothing to combine: give at least one strength field".into(),
            ));
        }
        let op = match op {
            ComposeOp::Blend(w) => {
                if w.len() != inputs.len() {
                    return Err(FieldError::Compose(format!(
                        "blend: {} weights for {} fields; give one weight per field",
                        w.len(),
                        inputs.len()
                    )));
                }
                if let Some(i) = w.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                    return Err(FieldError::Compose(format!(
                        "blend: weight {i} = {} must be finite and ≥ 0",
                        w[i]
                    )));
                }
                let total: f64 = w.iter().sum();
                if !(total > 0.0) {
                    return Err(FieldError::Compose(
                        "blend: the weights sum to 0; give at least one positive weight".into(),
                    ));
                }
                ComposeOp::Blend(w.iter().map(|x| x / total).collect())
            }
            op => op,
        };
        Ok(Compose { inputs, op })
    }
}

impl StrengthField for Compose {
    fn eval(&self, x: Vec3) -> (f64, Vec3) {
        let mut it = self.inputs.iter().map(|f| f.eval(x));
        match &self.op {
            ComposeOp::Min => it
                .reduce(|a, b| if b.0 < a.0 { b } else { a })
                .expect("non-empty"),
            ComposeOp::Max => it
                .reduce(|a, b| if b.0 > a.0 { b } else { a })
                .expect("non-empty"),
            ComposeOp::Multiply => it
                .reduce(|(a, da), (b, db)| (a * b, [0, 1, 2].map(|k| da[k] * b + a * db[k])))
                .expect("non-empty"),
            ComposeOp::Blend(w) => {
                let (mut s, mut g) = (0.0, [0.0; 3]);
                for ((v, d), &wi) in it.by_ref().zip(w) {
                    s += wi * v;
                    for k in 0..3 {
                        g[k] += wi * d[k];
                    }
                }
                (s, g)
            }
        }
    }
    fn s_min(&self) -> f64 {
        let m = self.inputs.iter().map(|f| f.s_min());
        match &self.op {
            ComposeOp::Min => m.fold(f64::INFINITY, f64::min),
            ComposeOp::Max => m.fold(0.0, f64::max),
            ComposeOp::Multiply => m.product(),
            ComposeOp::Blend(w) => m.zip(w).map(|(s, w)| s * w).sum(),
        }
    }
    fn feature_size(&self) -> f64 {
        self.inputs
            .iter()
            .map(|f| f.feature_size())
            .fold(f64::INFINITY, f64::min)
    }
    fn describe(&self) -> String {
        let name = match &self.op {
            ComposeOp::Min => "min",
            ComposeOp::Max => "max",
            ComposeOp::Multiply => "multiply",
            ComposeOp::Blend(_) => "blend",
        };
        let parts: Vec<String> = self.inputs.iter().map(|f| f.describe()).collect();
        format!("{name}({})", parts.join(", "))
    }
}
