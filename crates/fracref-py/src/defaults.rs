//! `defaults()`: the core's `Default`s and preset table as dicts, so the Python layer states
//! no default of its own (tests/test_defaults.py keeps the stub, wrappers and CLI to them).

use fracref_core::field::{PresetParams, PRESET_DEFAULTS, WIDTH_EDGES};
use fracref_core::refine::RefineOptions;
use fracref_core::sim::{Material, SimOptions};
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyDict};

/// A dict of the named (copied) fields of a struct value or reference.
macro_rules! fields {
    ($py:expr, $value:expr, $($f:ident),+) => {{
        let (d, v) = (PyDict::new($py), $value);
        $(d.set_item(stringify!($f), v.$f)?;)+
        d
    }};
}
pub(crate) use fields;

/// `Type { field: field.unwrap_or(Type::default().field), .. }` for binding parameters named
/// as the fields: `None` means the core's `Default`.
macro_rules! or_default {
    ($t:ident: $($f:ident),+) => {{
        let d = $t::default();
        $t { $($f: $f.unwrap_or(d.$f)),+ }
    }};
}
pub(crate) use or_default;

/// `Type { field: obj.field, .. }` read from a Python object's attributes of the same names.
macro_rules! attributes {
    ($obj:expr, $t:ident: $($f:ident),+) => {
        $t { $($f: $obj.getattr(stringify!($f))?.extract()?),+ }
    };
}
pub(crate) use attributes;

/// `{"refine": RefineOptions, "sim": SimOptions, "materials": {name: Material::name()},
/// "preset": PresetParams' contrast and seed,
/// "presets": {name: {scale, s_min, feature_scale}}, "stress": {width_edges}}`, each the core's
/// `Default` (`feature_scale`: the scale `fracref refine` gives a preset, in mean crack edges).
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let refine = fields! {
        py, RefineOptions::default(), target_edge, max_edge, coarse_factor, vertex_budget,
        iterations, flow_steps, travel_sweeps, candidates, resolve_tolerance, cage_margin, seed,
        check_invariants
    };
    let sim = fields! {
        py, SimOptions::default(), duration, fps, substeps, iterations, seed, max_separations,
        min_piece, heal_slits
    };
    let materials = PyDict::new(py);
    for (name, m) in [
        ("brittle", Material::brittle()),
        ("wood", Material::wood()),
        ("jello", Material::jello()),
        ("clay", Material::clay()),
    ] {
        // Every field, or this does not compile: a new one cannot go missing from the dict
        // (the binding's `attributes!` struct literal and Python's `Material(**m)` are as strict).
        let Material {
            density,
            youngs,
            poisson,
            strength,
            strength_jitter,
            damping,
            yield_strain,
            plastic_rate,
            friction,
            crack_stretch,
            max_stretch,
        } = m;
        let entry = [
            ("density", density),
            ("youngs", youngs),
            ("poisson", poisson),
            ("strength", strength),
            ("strength_jitter", strength_jitter),
            ("damping", damping),
            ("yield_strain", yield_strain),
            ("plastic_rate", plastic_rate),
            ("friction", friction),
            ("crack_stretch", crack_stretch),
            ("max_stretch", max_stretch),
        ];
        materials.set_item(name, entry.into_py_dict(py)?)?;
    }
    let presets = PyDict::new(py);
    for (name, scale, s_min, feature) in PRESET_DEFAULTS {
        let entry = [
            ("scale", scale),
            ("s_min", s_min),
            ("feature_scale", feature),
        ];
        presets.set_item(name, entry.into_py_dict(py)?)?;
    }
    let d = PyDict::new(py);
    d.set_item("refine", refine)?;
    d.set_item("sim", sim)?;
    d.set_item("materials", materials)?;
    d.set_item(
        "preset",
        fields! { py, PresetParams::default(), contrast, seed },
    )?;
    d.set_item("presets", presets)?;
    d.set_item("stress", [("width_edges", WIDTH_EDGES)].into_py_dict(py)?)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(defaults, m)?)
}
