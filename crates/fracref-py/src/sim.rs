//! Bindings of `fracref_core::sim`: the lattice mesher and the fracture solver.

use fracref_core::mesh::tet::RestFaces;
use fracref_core::sim::{
    lattice, simulate as core_simulate, LatticeSize, Material, Plate, Prescribed, Scene, SimError,
    SimOptions, Sphere,
};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{float_rows, index_rows, points, rows_to_py, scalars, triangle_mesh};
use crate::defaults::fields;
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

fn vec3(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<[f64; 3]> {
    let s = scalars(a);
    if s.len() != 3 {
        return Err(invalid(format!(
            "{name}: expected 3 values, got {}",
            s.len()
        )));
    }
    Ok([s[0], s[1], s[2]])
}

/// Run the fracture solver. `spheres` rows: centre, velocity, radius, release time; `plates` rows: point,
/// normal, velocity, release time; `prescribed_nodes` move at `prescribed_velocities`.
/// `heal_slits`: None for the core's default. `progress(done, total)` is called after every frame. Returns the animation's arrays and
/// statistics as a dict. Raises `InputError` for bad parameters, `KeyboardInterrupt` on Ctrl-C.
#[pyfunction]
#[pyo3(signature = (
    rest, tets, inside_fraction, positions, velocities, *, gravity, ground, spheres, plates,
    prescribed_nodes, prescribed_velocities, face_strength, density, youngs, poisson, strength,
    strength_jitter, damping, yield_strain, plastic_rate, friction, crack_stretch, max_stretch,
    duration, fps, substeps, iterations, seed, max_separations, min_piece, heal_slits=None,
    progress=None
))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    rest: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, i64>,
    inside_fraction: PyReadonlyArray1<'py, f64>,
    positions: PyReadonlyArray2<'py, f64>,
    velocities: PyReadonlyArray2<'py, f64>,
    gravity: PyReadonlyArray1<'py, f64>,
    ground: Option<f64>,
    spheres: PyReadonlyArray2<'py, f64>,
    plates: PyReadonlyArray2<'py, f64>,
    prescribed_nodes: PyReadonlyArray1<'py, i64>,
    prescribed_velocities: PyReadonlyArray2<'py, f64>,
    face_strength: Option<PyReadonlyArray1<'py, f64>>,
    density: f64,
    youngs: f64,
    poisson: f64,
    strength: f64,
    strength_jitter: f64,
    damping: f64,
    yield_strain: f64,
    plastic_rate: f64,
    friction: f64,
    crack_stretch: f64,
    max_stretch: f64,
    duration: f64,
    fps: f64,
    substeps: usize,
    iterations: usize,
    seed: u64,
    max_separations: usize,
    min_piece: f64,
    heal_slits: Option<f64>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let nodes = crate::convert::indices("prescribed_nodes", &prescribed_nodes)?;
    let pv = points("prescribed_velocities", &prescribed_velocities)?;
    if pv.len() != nodes.len() {
        return Err(invalid(
            "prescribed_velocities needs one row per prescribed node",
        ));
    }
    let scene = Scene {
        rest: points("rest", &rest)?,
        tets: index_rows::<4>("tets", &tets)?,
        inside_fraction: scalars(&inside_fraction),
        positions: points("positions", &positions)?,
        velocities: points("velocities", &velocities)?,
        gravity: vec3("gravity", &gravity)?,
        ground,
        spheres: float_rows::<8>("spheres", &spheres)?
            .into_iter()
            .map(|r| Sphere {
                center: [r[0], r[1], r[2]],
                velocity: [r[3], r[4], r[5]],
                radius: r[6],
                release: r[7],
            })
            .collect(),
        plates: float_rows::<10>("plates", &plates)?
            .into_iter()
            .map(|r| Plate {
                point: [r[0], r[1], r[2]],
                normal: [r[3], r[4], r[5]],
                velocity: [r[6], r[7], r[8]],
                release: r[9],
            })
            .collect(),
        prescribed: nodes
            .iter()
            .zip(&pv)
            .map(|(&n, &v)| Prescribed {
                nodes: vec![n],
                velocity: v,
            })
            .collect(),
        face_strength: face_strength.map(|a| scalars(&a)),
    };
    let material = Material {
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
    };
    let options = SimOptions {
        duration,
        fps,
        substeps,
        iterations,
        seed,
        max_separations,
        min_piece,
        heal_slits: heal_slits.unwrap_or(SimOptions::default().heal_slits),
    };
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
        core_simulate(&scene, &material, &options, &mut report)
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
        py, &out, pieces, separated_faces, flagged_faces, healed_faces, substeps, deepest_contact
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
    Ok(())
}
