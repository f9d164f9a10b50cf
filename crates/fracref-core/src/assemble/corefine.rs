//! Corefinement of the exterior surface E with the crack network: every triangle–triangle
//! intersection becomes a polyline whose vertices are shared by both meshes.
//!
//! In general position (which [`super::assemble`] guarantees by perturbing the crack, see
//! there) two triangles meet in a segment whose two ends are each an *edge of one crossing the
//! other triangle*. Every such end point is keyed by its `(edge, triangle)` pair and created
//! once, so the E faces around an E edge and the crack faces around a crack edge all use the
//! same vertex. Every decision (which side of a plane, whether an edge passes through a
//! triangle) is an exact `orient3d` sign; a zero sign is a degeneracy reported to the caller,
//! never resolved by guessing. Only the positions of the new points are rounded.
//!
//! Each cut triangle is then re-triangulated by a 2-D constrained Delaunay triangulation
//! (spade) in its own plane, with its boundary split at the points on its edges and every
//! intersection segment as a constraint.

use rayon::prelude::*;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use super::IdMap;
use crate::mesh::bvh::{Aabb, Bvh};
use crate::mesh::vec3::{add, bounding_box, scale, sub, triangle_normal2, Vec3};

/// A configuration that is not in general position (or that rounding made inconsistent).
#[derive(Debug, Clone)]
pub(crate) struct Degenerate(pub String);

/// `orient3d` with the sign convention of this module: positive when `d` lies on the side
/// that the normal of the counter-clockwise triangle `a, b, c` points to.
#[inline]
pub(crate) fn side(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    -crate::mesh::predicates::orient3d(a, b, c, d)
}

/// An intersection point, keyed by the pair that creates it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum Key {
    /// E edge `edge` crossing crack face `face`.
    Ec {
        /// E edge id.
        edge: u32,
        /// Crack face.
        face: u32,
    },
    /// Crack edge `edge` crossing E face `face`.
    Ce {
        /// Crack edge id.
        edge: u32,
        /// E face.
        face: u32,
    },
}

/// Undirected edges of a triangle mesh.
pub(crate) struct Edges {
    /// #E × 2 end vertices, lower id first.
    pub ends: Vec<[u32; 2]>,
    /// #F × 3: edge `k` of face `f` joins `f[k]` and `f[(k + 1) % 3]`.
    pub of_face: Vec<[u32; 3]>,
}

impl Edges {
    /// Edge ids in increasing order of `(lower end, upper end)`, so they do not depend on
    /// the face order or the thread count.
    pub(crate) fn new(faces: &[[u32; 3]]) -> Self {
        let mut half: Vec<(u64, u32)> = faces
            .par_iter()
            .enumerate()
            .flat_map_iter(|(f, t)| {
                (0..3).map(move |k| {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    (
                        (u64::from(a.min(b)) << 32) | u64::from(a.max(b)),
                        (3 * f + k) as u32,
                    )
                })
            })
            .collect();
        half.par_sort_unstable();
        let mut ends = Vec::with_capacity(faces.len() * 3 / 2);
        let mut of_face = vec![[0u32; 3]; faces.len()];
        let mut last = u64::MAX;
        for &(key, slot) in &half {
            if key != last {
                ends.push([(key >> 32) as u32, key as u32]);
                last = key;
            }
            of_face[(slot / 3) as usize][(slot % 3) as usize] = (ends.len() - 1) as u32;
        }
        Edges { ends, of_face }
    }
}

/// Where a face of the corefined meshes came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Origin {
    /// A piece of E face `.0`.
    Exterior(u32),
    /// A piece of crack face `.0`.
    Crack(u32),
}

/// E and the crack, corefined.
pub(crate) struct Corefined {
    /// Every vertex: E's (ids `0..#VE`), the crack's (`#VE..#VE + #VC`), then the
    /// intersection points.
    pub positions: Vec<Vec3>,
    /// The faces of both meshes after cutting, with the orientation of their source face
    /// (crack faces outside E's bounding box left out: they cannot be inside E).
    pub faces: Vec<[u32; 3]>,
    /// Per face, its source.
    pub origin: Vec<Origin>,
    /// How many intersection points were created.
    pub intersection_points: usize,
}

/// The two ends of the intersection segment of E face `t` and crack face `c`, if they meet.
fn pair_segment(
    t: u32,
    c: u32,
    c_input: u32,
    tp: [Vec3; 3],
    cp: [Vec3; 3],
    te: [u32; 3],
    ce: [u32; 3],
) -> Result<Option<[Key; 2]>, Degenerate> {
    let degenerate = || {
        Degenerate(format!("E face {t} and crack face {c_input} touch without crossing (a vertex on the other's plane or an edge through the other's edge)"))
    };
    let st = cp.map(|q| side(tp[0], tp[1], tp[2], q));
    if st.contains(&0.0) {
        return Err(degenerate());
    }
    if st.iter().all(|&s| s > 0.0) || st.iter().all(|&s| s < 0.0) {
        return Ok(None);
    }
    let sc = tp.map(|p| side(cp[0], cp[1], cp[2], p));
    if sc.contains(&0.0) {
        return Err(degenerate());
    }
    if sc.iter().all(|&s| s > 0.0) || sc.iter().all(|&s| s < 0.0) {
        return Ok(None);
    }
    let mut ends = [Key::Ec { edge: 0, face: 0 }; 4];
    let mut n = 0;
    // An edge crossing the other plane passes through the other triangle exactly when it
    // sees the three edges of that triangle turning the same way.
    let through = |p: Vec3, q: Vec3, tri: [Vec3; 3]| -> Result<bool, Degenerate> {
        let o = [0, 1, 2].map(|j| side(p, q, tri[j], tri[(j + 1) % 3]));
        if o.contains(&0.0) {
            return Err(degenerate());
        }
        Ok(o.iter().all(|&s| s > 0.0) || o.iter().all(|&s| s < 0.0))
    };
    for k in 0..3 {
        let j = (k + 1) % 3;
        if (sc[k] > 0.0) != (sc[j] > 0.0) && through(tp[k], tp[j], cp)? {
            ends[n] = Key::Ec {
                edge: te[k],
                face: c,
            };
            n += 1;
        }
        if (st[k] > 0.0) != (st[j] > 0.0) && through(cp[k], cp[j], tp)? {
            ends[n] = Key::Ce {
                edge: ce[k],
                face: t,
            };
            n += 1;
        }
    }
    match n {
        0 => Ok(None),
        2 => Ok(Some([ends[0], ends[1]])),
        _ => Err(degenerate()),
    }
}

/// Where segment `a → b` crosses the plane of triangle `tri`, and at which parameter.
fn crossing(a: Vec3, b: Vec3, tri: [Vec3; 3]) -> (f64, Vec3) {
    let da = side(tri[0], tri[1], tri[2], a);
    let db = side(tri[0], tri[1], tri[2], b);
    let s = da / (da - db);
    (s, add(a, scale(sub(b, a), s)))
}

/// Corefine E (`ev` #VE × 3, `ef` #FE × 3) with the crack (`cv` #VC × 3, `cf` #FC × 3).
pub(crate) fn corefine(
    ev: &[Vec3],
    ef: &[[u32; 3]],
    cv: &[Vec3],
    cf_all: &[[u32; 3]],
) -> Result<Corefined, Degenerate> {
    // Only crack faces whose box meets E's box can cut it (a point on a crack edge inside E
    // lies in the box of every face around that edge, so edges stay whole). `cf` and every
    // crack face id below are local to this subset; `near` maps them back.
    let (elo, ehi) = bounding_box(ev).unwrap_or(([0.0; 3], [0.0; 3]));
    let near: Vec<u32> = (0..cf_all.len() as u32)
        .into_par_iter()
        .filter(|&c| {
            let Aabb { lo, hi } = Aabb::of(&cf_all[c as usize].map(|i| cv[i as usize]));
            (0..3).all(|k| !(lo[k] > ehi[k]) && !(elo[k] > hi[k]))
        })
        .collect();
    let cf_near: Vec<[u32; 3]> = near.iter().map(|&c| cf_all[c as usize]).collect();
    let cf = &cf_near[..];
    let e_edges = Edges::new(ef);
    let c_edges = Edges::new(cf);
    let tri = |v: &[Vec3], f: [u32; 3]| f.map(|i| v[i as usize]);
    let boxes: Vec<Aabb> = cf.par_iter().map(|&f| Aabb::of(&tri(cv, f))).collect();
    let bvh = Bvh::build(&boxes);
    // Every intersecting pair, in E face order (the order fixes the ids, whatever the threads).
    let per_face: Vec<Vec<(u32, [Key; 2])>> = ef
        .par_iter()
        .enumerate()
        .map(|(t, &f)| {
            let tp = tri(ev, f);
            let mut cand = Vec::new();
            bvh.query_exact(&Aabb::of(&tp), &boxes, &mut cand);
            let mut out = Vec::new();
            for c in cand {
                let cfc = cf[c as usize];
                if let Some(seg) = pair_segment(
                    t as u32,
                    c,
                    near[c as usize],
                    tp,
                    tri(cv, cfc),
                    e_edges.of_face[t],
                    c_edges.of_face[c as usize],
                )? {
                    out.push((c, seg));
                }
            }
            Ok(out)
        })
        .collect::<Result<_, Degenerate>>()?;

    let nv0 = (ev.len() + cv.len()) as u32;
    let mut ids: IdMap<Key, u32> = IdMap::default();
    let mut keys: Vec<Key> = Vec::new();
    let mut e_segments: Vec<Vec<[u32; 2]>> = vec![Vec::new(); ef.len()];
    let mut c_segments: Vec<Vec<[u32; 2]>> = vec![Vec::new(); cf.len()];
    for (t, pairs) in per_face.iter().enumerate() {
        for &(c, seg) in pairs {
            let [a, b] = seg.map(|k| {
                *ids.entry(k).or_insert_with(|| {
                    keys.push(k);
                    nv0 + keys.len() as u32 - 1
                })
            });
            e_segments[t].push([a, b]);
            c_segments[c as usize].push([a, b]);
        }
    }
    let points: Vec<(f64, Vec3)> = keys
        .par_iter()
        .map(|&k| match k {
            Key::Ec { edge, face } => {
                let [a, b] = e_edges.ends[edge as usize];
                crossing(ev[a as usize], ev[b as usize], tri(cv, cf[face as usize]))
            }
            Key::Ce { edge, face } => {
                let [a, b] = c_edges.ends[edge as usize];
                crossing(cv[a as usize], cv[b as usize], tri(ev, ef[face as usize]))
            }
        })
        .collect();
    // Points on each edge, sorted along it from its lower end.
    let mut e_on_edge: IdMap<u32, Vec<(f64, u32)>> = IdMap::default();
    let mut c_on_edge: IdMap<u32, Vec<(f64, u32)>> = IdMap::default();
    for (i, (&k, &(s, _))) in keys.iter().zip(&points).enumerate() {
        let id = nv0 + i as u32;
        match k {
            Key::Ec { edge, .. } => e_on_edge.entry(edge).or_default().push((s, id)),
            Key::Ce { edge, .. } => c_on_edge.entry(edge).or_default().push((s, id)),
        }
    }
    for list in e_on_edge.values_mut().chain(c_on_edge.values_mut()) {
        list.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    }

    let mut positions = Vec::with_capacity(nv0 as usize + keys.len());
    positions.extend_from_slice(ev);
    positions.extend_from_slice(cv);
    positions.extend(points.iter().map(|p| p.1));

    let ve = ev.len() as u32;
    let e_global: Vec<[u32; 3]> = ef.to_vec();
    let c_global: Vec<[u32; 3]> = cf.iter().map(|f| f.map(|i| i + ve)).collect();
    let e_faces = cut_mesh(
        &|f| format!("E face {f}"),
        &e_global,
        ef,
        &e_edges,
        &e_on_edge,
        &e_segments,
        &positions,
    )?;
    let c_faces = cut_mesh(
        &|f| format!("crack face {}", near[f]),
        &c_global,
        cf,
        &c_edges,
        &c_on_edge,
        &c_segments,
        &positions,
    )?;
    let mut faces = Vec::with_capacity(e_faces.len() + c_faces.len());
    let mut origin = Vec::with_capacity(faces.capacity());
    for (t, sub) in e_faces.into_iter().enumerate() {
        origin.extend(std::iter::repeat(Origin::Exterior(t as u32)).take(sub.len()));
        faces.extend(sub);
    }
    // Crack faces outside E's box are outside E: they are left out here (a crack part
    // inside the box that only they joined to the rest is then a shell of its own, which
    // the winding number places outside).
    for (i, sub) in c_faces.into_iter().enumerate() {
        origin.extend(std::iter::repeat(Origin::Crack(near[i])).take(sub.len()));
        faces.extend(sub);
    }
    Ok(Corefined {
        positions,
        faces,
        origin,
        intersection_points: keys.len(),
    })
}

/// The faces replacing each face of one mesh (`global` its faces in global vertex ids,
/// `local` in its own ids, which the edge lists use).
fn cut_mesh(
    name: &(dyn Fn(usize) -> String + Sync),
    global: &[[u32; 3]],
    local: &[[u32; 3]],
    edges: &Edges,
    on_edge: &IdMap<u32, Vec<(f64, u32)>>,
    segments: &[Vec<[u32; 2]>],
    positions: &[Vec3],
) -> Result<Vec<Vec<[u32; 3]>>, Degenerate> {
    (0..global.len())
        .into_par_iter()
        .map(|f| {
            let e = edges.of_face[f];
            let lists = e.map(|id| on_edge.get(&id));
            if segments[f].is_empty() && lists.iter().all(Option::is_none) {
                return Ok(vec![global[f]]);
            }
            // The boundary loop, corner k to corner k + 1 along edge k.
            let mut boundary = Vec::new();
            for k in 0..3 {
                boundary.push(global[f][k]);
                if let Some(list) = lists[k] {
                    let forward = local[f][k] < local[f][(k + 1) % 3];
                    if forward {
                        boundary.extend(list.iter().map(|p| p.1));
                    } else {
                        boundary.extend(list.iter().rev().map(|p| p.1));
                    }
                }
            }
            retriangulate(global[f], &boundary, &segments[f], positions)
                .map_err(|why| Degenerate(format!("{}: {why}", name(f))))
        })
        .collect()
}

/// Constrained Delaunay triangulation of one cut triangle (`corners` in global ids) in its
/// plane: the polygon `boundary` (closed, counter-clockwise like the triangle) with every
/// segment of `segments` as a constraint. The output keeps the triangle's orientation.
fn retriangulate(
    corners: [u32; 3],
    boundary: &[u32],
    segments: &[[u32; 2]],
    positions: &[Vec3],
) -> Result<Vec<[u32; 3]>, String> {
    let p = corners.map(|i| positions[i as usize]);
    let n = triangle_normal2(p[0], p[1], p[2]);
    let axis = (0..3)
        .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(2);
    // Dropping the dominant axis keeps the orientation when that normal component is positive.
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    let flip = n[axis] < 0.0;
    let origin = p[0];
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    let mut global_of: Vec<u32> = Vec::new();
    let mut handle_of: IdMap<u32, spade::handles::FixedVertexHandle> = IdMap::default();
    let mut insert = |cdt: &mut ConstrainedDelaunayTriangulation<Point2<f64>>,
                      g: u32|
     -> Result<spade::handles::FixedVertexHandle, String> {
        if let Some(&h) = handle_of.get(&g) {
            return Ok(h);
        }
        let x = sub(positions[g as usize], origin);
        let h = cdt
            .insert(Point2::new(x[i], x[j]))
            .map_err(|e| format!("cannot triangulate ({e:?})"))?;
        if h.index() < global_of.len() {
            return Err(format!(
                "points {} and {g} coincide after rounding",
                global_of[h.index()]
            ));
        }
        global_of.push(g);
        handle_of.insert(g, h);
        Ok(h)
    };
    let mut constraints = Vec::with_capacity(boundary.len() + segments.len());
    for k in 0..boundary.len() {
        let a = insert(&mut cdt, boundary[k])?;
        let b = insert(&mut cdt, boundary[(k + 1) % boundary.len()])?;
        constraints.push((a, b));
    }
    for s in segments {
        let a = insert(&mut cdt, s[0])?;
        let b = insert(&mut cdt, s[1])?;
        constraints.push((a, b));
    }
    for &(a, b) in &constraints {
        if cdt.exists_constraint(a, b) {
            continue;
        }
        if cdt.try_add_constraint(a, b).is_empty() || !cdt.exists_constraint(a, b) {
            return Err(format!(
                "cut segment {}–{} crosses another or passes through a point after rounding",
                global_of[a.index()],
                global_of[b.index()]
            ));
        }
    }
    // Faces reachable from the outside without crossing a constraint lie outside the polygon.
    // Per inner face: its three neighbours across non-constraint edges (`OUTER` for the
    // unbounded face, `WALL` behind a constraint).
    const OUTER: usize = usize::MAX;
    const WALL: usize = usize::MAX - 1;
    let nf = cdt.num_all_faces();
    let mut across = vec![[WALL; 3]; nf];
    for face in cdt.inner_faces() {
        let fi = face.fix().index();
        for (k, e) in face.adjacent_edges().iter().enumerate() {
            across[fi][k] = if e.as_undirected().is_constraint_edge() {
                WALL
            } else {
                e.rev().face().as_inner().map_or(OUTER, |g| g.fix().index())
            };
        }
    }
    let mut outside = vec![false; nf];
    let mut stack: Vec<usize> = (0..nf).filter(|&f| across[f].contains(&OUTER)).collect();
    while let Some(fi) = stack.pop() {
        if outside[fi] {
            continue;
        }
        outside[fi] = true;
        stack.extend(across[fi].iter().filter(|&&g| g < WALL && !outside[g]));
    }
    let mut out = Vec::new();
    for face in cdt.inner_faces() {
        if outside[face.fix().index()] {
            continue;
        }
        let v = face.vertices().map(|h| global_of[h.fix().index()]);
        out.push(if flip { [v[0], v[2], v[1]] } else { v });
    }
    Ok(out)
}
