//! Bindings of `fracref_core::sim`: the lattice mesher and the fracture solver.

use fracref_core::mesh::tet::RestFaces;
use fracref_core::sim::{
    lattice, simulate as core_simulate, Body, LatticeSize, Material, Scene, SimError, SimOptions,
};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{index_rows, points, rows_to_py, scalars, triangle_mesh};
use crate::defaults::{attributes, fields, or_default};
use crate::errors::{input_error, invalid};

/// The BCC lattice clipped to a surface: `(vertices, tets, inside_fraction, cell)`.
#[pyfunction]
#[pyo3(signature = (vertices, faces, *, tets=None, cell=None))]
#[allow(clippy::type_complexity)]
fn lattice_tetmesh<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
    tets: Option<usize>,
    cell: Option<f64>,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
)> {
    let (v, f) = triangle_mesh(&vertices, &faces)?;
    let size = match (tets, cell) {
        (_, Some(h)) => LatticeSize::Cell(h),
        (Some(n), None) => LatticeSize::Tets(n),
        (None, None) => LatticeSize::Tets(3000),
    };
    let l = py
        .detach(|| lattice(&v, &f, size))
        .map_err(|e| input_error(&e))?;
    let t: Vec<[i64; 4]> = l.tets.iter().map(|t| t.map(i64::from)).collect();
    Ok((
        rows_to_py(py, &l.vertices),
        rows_to_py(py, &t),
        l.inside_fraction.into_pyarray(py),
        l.cell,
    ))
}

/// The interior faces of a tet mesh in the order `simulate`'s `face_strength` uses:
/// `(tet_pairs (K, 2), nodes (K, 3))`.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn interior_faces<'py>(
    py: Python<'py>,
    tets: PyReadonlyArray2<'py, i64>,
    node_count: usize,
) -> PyResult<(Bound<'py, PyArray2<i64>>, Bound<'py, PyArray2<i64>>)> {
    let t = index_rows::<4>("tets", &tets)?;
    if t.iter().flatten().any(|&i| i as usize >= node_count) {
        return Err(invalid("tets refer to nodes beyond node_count"));
    }
    let identity: Vec<u32> = (0..node_count as u32).collect();
    let faces = py.detach(|| RestFaces::build(&t, &identity));
    let pairs: Vec<[i64; 2]> = faces
        .interior
        .iter()
        .map(|[a, b]| [a.tet as i64, b.tet as i64])
        .collect();
    let nodes: Vec<[i64; 3]> = faces
        .interior
        .iter()
        .map(|[a, _]| a.nodes(&t).map(i64::from))
        .collect();
    Ok((rows_to_py(py, &pairs), rows_to_py(py, &nodes)))
}

/// The object of a scenario (`fracref_core::sim::Body`): `rest` in the mesh's units, simulated
/// at `meters_per_unit` metres per unit; `face_strength` per interior face (`interior_faces`).
#[pyclass(name = "Body", module = "fracref._core", frozen)]
struct PyBody(Body);

#[pymethods]
impl PyBody {
    #[new]
    #[pyo3(signature = (rest, tets, inside_fraction, *, face_strength=None, meters_per_unit=1.0))]
    fn new(
        rest: PyReadonlyArray2<'_, f64>,
        tets: PyReadonlyArray2<'_, i64>,
        inside_fraction: PyReadonlyArray1<'_, f64>,
        face_strength: Option<PyReadonlyArray1<'_, f64>>,
        meters_per_unit: f64,
    ) -> PyResult<Self> {
        Ok(PyBody(Body {
            rest: points("rest", &rest)?,
            tets: index_rows::<4>("tets", &tets)?,
            inside_fraction: scalars(&inside_fraction),
            face_strength: face_strength.map(|a| scalars(&a)),
            meters_per_unit,
        }))
    }
}

/// A scenario's scene (`fracref_core::sim::Scene`): the body placed in the world with its
/// ground, colliders and gripped nodes. One constructor per scenario, parameters in SI units.
#[pyclass(name = "Scene", module = "fracref._core", frozen)]
struct PyScene(Scene);

#[pymethods]
impl PyScene {
    #[staticmethod]
    #[pyo3(signature = (body, *, height, tilt))]
    fn drop(body: &PyBody, height: f64, tilt: f64) -> Self {
        PyScene(Scene::drop(body.0.clone(), height, tilt))
    }

    #[staticmethod]
    #[pyo3(signature = (body, *, speed, radius=None, impact_time))]
    fn smash(body: &PyBody, speed: f64, radius: Option<f64>, impact_time: f64) -> Self {
        PyScene(Scene::smash(body.0.clone(), speed, radius, impact_time))
    }

    #[staticmethod]
    #[pyo3(signature = (body, *, pull_speed, grip))]
    fn tear(body: &PyBody, pull_speed: f64, grip: f64) -> PyResult<Self> {
        Scene::tear(body.0.clone(), pull_speed, grip)
            .map(PyScene)
            .map_err(|e| input_error(&e))
    }

    #[staticmethod]
    #[pyo3(signature = (body, *, push_speed, grip, grain, duration))]
    fn bend(
        body: &PyBody,
        push_speed: f64,
        grip: f64,
        grain: f64,
        duration: f64,
    ) -> PyResult<Self> {
        Scene::bend(body.0.clone(), push_speed, grip, grain, duration)
            .map(PyScene)
            .map_err(|e| input_error(&e))
    }

    #[staticmethod]
    #[pyo3(signature = (body, *, squash_speed=None, squash, release=None, duration))]
    fn squash(
        body: &PyBody,
        squash_speed: Option<f64>,
        squash: f64,
        release: Option<f64>,
        duration: f64,
    ) -> Self {
        PyScene(Scene::squash(
            body.0.clone(),
            squash_speed,
            squash,
            release,
            duration,
        ))
    }
}

/// Run the fracture solver on `scene` with `material` (a `fracref.sim.Material`, read by its
/// attribute names). Options: None for `SimOptions::default()`'s. `progress(done, total)` is
/// called after every frame. Returns the animation's arrays and statistics as a dict. Raises
/// `InputError` for bad parameters, `KeyboardInterrupt` on Ctrl-C.
#[pyfunction]
#[pyo3(signature = (
    scene, material, *, duration=None, fps=None, substeps=None, iterations=None, seed=None,
    max_separations=None, min_piece=None, heal_slits=None, progress=None
))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    scene: &PyScene,
    material: &Bound<'py, PyAny>,
    duration: Option<f64>,
    fps: Option<f64>,
    substeps: Option<usize>,
    iterations: Option<usize>,
    seed: Option<u64>,
    max_separations: Option<usize>,
    min_piece: Option<f64>,
    heal_slits: Option<f64>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let material = attributes!(material, Material: density, youngs, poisson, strength, strength_jitter,
        damping, yield_strain, plastic_rate, friction, crack_stretch, max_stretch);
    let options = or_default!(SimOptions: duration, fps, substeps, iterations, seed,
        max_separations, min_piece, heal_slits);
    let scene = &scene.0;
    let mut callback_error: Option<PyErr> = None;
    let result = py.detach(|| {
        let mut report = |done: usize, total: usize| -> bool {
            Python::attach(|py| {
                if let Err(e) = py.check_signals() {
                    callback_error = Some(e);
                    return false;
                }
                if let Some(cb) = &progress {
                    if let Err(e) = cb.call1(py, (done, total)) {
                        callback_error = Some(e);
                        return false;
                    }
                }
                true
            })
        };
        core_simulate(scene, &material, &options, &mut report)
    });
    let out = match result {
        Ok(out) => out,
        Err(SimError::Interrupted) => {
            return Err(callback_error
                .unwrap_or_else(|| pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted")))
        }
        Err(e) => return Err(input_error(&e)),
    };
    let a = &out.animation;
    let d = fields! {
        py, &out, pieces, separated_faces, flagged_faces, healed_faces, substeps, deepest_contact,
        settled_contact
    };
    d.set_item("rest_positions", rows_to_py(py, &a.rest_positions))?;
    let t: Vec<[i64; 4]> = a.tets.iter().map(|t| t.map(i64::from)).collect();
    d.set_item("tets", rows_to_py(py, &t))?;
    d.set_item("times", a.times.clone().into_pyarray(py))?;
    let frames = rows_to_py(py, &a.frames);
    let frames = numpy::PyArrayMethods::reshape(&frames, [a.frame_count(), a.node_count(), 3])?;
    d.set_item("frames", frames)?;
    let ct: Vec<[i64; 2]> = a
        .crack_tets
        .as_deref()
        .unwrap_or_default()
        .iter()
        .map(|p| p.map(i64::from))
        .collect();
    d.set_item("crack_tets", rows_to_py(py, &ct))?;
    d.set_item(
        "crack_times",
        a.crack_times.clone().unwrap_or_default().into_pyarray(py),
    )?;
    let origin: Vec<i64> = a
        .node_origin
        .as_deref()
        .unwrap_or_default()
        .iter()
        .map(|&x| x as i64)
        .collect();
    d.set_item("node_origin", origin.into_pyarray(py))?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(lattice_tetmesh, m)?)?;
    m.add_function(wrap_pyfunction!(interior_faces, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_class::<PyBody>()?;
    m.add_class::<PyScene>()?;
    Ok(())
}
