"""Stage ⑦, USD: the animated fragments as one ``.usd`` / ``.usda`` / ``.usdc`` file.

Layout (standard ``UsdGeom`` schemas only, so usdview, Houdini and Blender read it)::

    /fracref                      Xform, the default prim
      /<name>                     Xform, one per object
        /fragment_000             Mesh: static topology, points + extent at every frame
          /exterior  /fracture    GeomSubset, family "materialBind", type "partition"
        /fragment_001 ...

Per mesh: ``subdivisionScheme = "none"``; primvars ``rest`` (point3f[], vertex: the material
position, to texture the interior in 3-D), ``fracture_time`` (float[], vertex: the vertex's
switch time in seconds, :data:`NEVER` when it never switches, the first frame's time when it
follows its own piece from the start), ``st`` (texCoord2f[], faceVarying: E's UVs on exterior
faces, a box projection in material space elsewhere) and ``piece`` (int, constant); optionally
``velocities`` at every frame. Time code = time × fps, so ``timeCodesPerSecond`` is the fps.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ..assemble import Fragments
from ..atomic import atomic_file
from ..errors import InputError
from ..lowres import LowresAnimation
from ..rig import Rig
from .uv import corner_st

__all__ = ["NEVER", "USD_EXTENSIONS", "usd_problems", "write_usd"]

NEVER = -1.0
"""``fracture_time`` of a vertex that never switches (it lies in a tet of its own piece)."""

USD_EXTENSIONS = (".usd", ".usda", ".usdc")

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0, "in": 0.0254, "ft": 0.3048}

Progress = Callable[[int, int], None]
"""``progress(frames done, frame count)``, called after every frame."""


def _pxr():  # noqa: ANN202
    try:
        from pxr import Sdf, Usd, UsdGeom, Vt
    except ImportError as exc:  # pragma: no cover - usd-core is a dependency
        raise InputError("USD export needs usd-core: pip install usd-core") from exc
    return Sdf, Usd, UsdGeom, Vt


def stage_settings(anim: LowresAnimation, up_axis: str | None, meters_per_unit: float | None) -> tuple[str, float, float]:
    """``(up axis, meters per unit, fps)`` from the options, else the animation's ``meta``
    (``up_axis``, ``meters_per_unit`` or ``units``), else ``Z``, 1 and the frame spacing."""
    axis = (up_axis or anim.meta.get("up_axis") or "Z").upper()
    if axis not in ("Y", "Z"):
        raise InputError(f"up_axis = {axis!r}: USD supports 'Y' or 'Z'")
    mpu = meters_per_unit if meters_per_unit is not None else anim.meta.get("meters_per_unit")
    if mpu is None and "units" in anim.meta:
        units = str(anim.meta["units"]).lower()
        if units not in _UNITS:
            raise InputError(f"meta units = {units!r}: use one of {sorted(_UNITS)} or pass meters_per_unit")
        mpu = _UNITS[units]
    mpu = 1.0 if mpu is None else float(mpu)
    if not mpu > 0:
        raise InputError(f"meters_per_unit = {mpu}: must be positive")
    fps = anim.fps or 24.0
    return axis, mpu, float(fps)


def time_code(t: float, fps: float) -> float:
    """The time code of ``t`` seconds: ``t × fps``, snapped to the nearest integer within 1e-6."""
    c = t * fps
    r = round(c)
    return float(r) if abs(c - r) < 1e-6 else float(c)


def check_scene(fragments: Fragments, rig: Rig, anim: LowresAnimation) -> None:
    """Raise :class:`InputError` unless ``rig`` binds exactly ``fragments`` for ``anim``."""
    if rig.fragment_count != len(fragments):
        raise InputError(f"the rig has {rig.fragment_count} fragments but {len(fragments)} were given; bind these fragments")
    for i, f in enumerate(fragments):
        if rig.fragment_slice(i).stop - rig.fragment_slice(i).start != len(f.vertices):
            raise InputError(f"fragment {i} has {len(f.vertices)} vertices but the rig binds {rig.fragment_slice(i).stop - rig.fragment_slice(i).start}; bind these fragments")
    if anim.node_count != rig.node_count:
        raise InputError(f"the animation has {anim.node_count} nodes but the rig was bound to {rig.node_count}; bind again")
    if anim.frame_count == 0:
        raise InputError("the animation has no frames to export")


def frames_with_velocity(rig: Rig, anim: LowresAnimation) -> Iterator[tuple[int, float, np.ndarray, np.ndarray]]:
    """``(k, t, positions, velocities)`` per frame; velocities by central differences (one-sided
    at the ends), holding at most three frames."""
    frames = _lookahead(rig.frames(anim))
    prev = None
    cur = next(frames)
    while cur is not None:
        nxt = next(frames)
        a = prev if prev is not None else cur
        b = nxt if nxt is not None else cur
        dt = b[1] - a[1]
        v = (b[2] - a[2]) / dt if dt > 0 else np.zeros_like(cur[2])
        yield cur[0], cur[1], cur[2], v
        prev, cur = cur, nxt


def _lookahead(it: Iterator) -> Iterator:
    """``it`` followed by one ``None``."""
    yield from it
    yield None


def write_usd(
    path: str | os.PathLike[str],
    fragments: Fragments,
    rig: Rig,
    anim: LowresAnimation,
    *,
    name: str = "object",
    up_axis: str | None = None,
    meters_per_unit: float | None = None,
    velocities: bool = False,
    progress: Progress | None = None,
) -> Path:
    """Write the animated ``fragments`` (driven by ``rig`` over ``anim``) to ``path`` atomically.

    The format follows the extension (``.usda`` text, ``.usd`` / ``.usdc`` binary crate). A
    failure or an interruption leaves nothing at ``path`` (nor a temporary file).
    """
    Sdf, Usd, UsdGeom, Vt = _pxr()
    target = Path(path)
    ext = target.suffix.lower()
    if ext not in USD_EXTENSIONS:
        raise InputError(f"{target}: a USD file must end in {', '.join(USD_EXTENSIONS)}")
    if not Sdf.Path.IsValidIdentifier(name):
        raise InputError(f"name = {name!r}: a USD prim name is letters, digits and _, not starting with a digit")
    check_scene(fragments, rig, anim)
    axis, mpu, fps = stage_settings(anim, up_axis, meters_per_unit)
    codes = [time_code(float(t), fps) for t in anim.times]
    st_all = corner_st(fragments)
    with atomic_file(target, suffix=ext) as tmp:
        layer = Sdf.Layer.CreateNew(str(tmp))
        if layer is None:
            raise InputError(f"{target}: USD could not create the file")
        try:
            stage = Usd.Stage.Open(layer)
            UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if axis == "Y" else UsdGeom.Tokens.z)
            UsdGeom.SetStageMetersPerUnit(stage, mpu)
            stage.SetTimeCodesPerSecond(fps)
            stage.SetFramesPerSecond(fps)
            stage.SetStartTimeCode(codes[0])
            stage.SetEndTimeCode(codes[-1])
            root = UsdGeom.Xform.Define(stage, "/fracref")
            stage.SetDefaultPrim(root.GetPrim())
            UsdGeom.Xform.Define(stage, f"/fracref/{name}")
            points_attrs, extent_attrs, vel_attrs, slices = [], [], [], []
            # Prims are defined through the Usd API (which needs change notices); the bulk
            # value writes below go in Sdf.ChangeBlocks.
            for i, frag in enumerate(fragments):
                mesh = UsdGeom.Mesh.Define(stage, f"/fracref/{name}/fragment_{i:03d}")
                faces = np.ascontiguousarray(frag.faces, dtype=np.int32)
                mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
                mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
                mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, dtype=np.int32)))
                mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.ravel()))
                kind = np.asarray(frag.face_kind)
                for code, label in enumerate(("exterior", "fracture")):
                    UsdGeom.Subset.CreateGeomSubset(
                        mesh,
                        label,
                        UsdGeom.Tokens.face,
                        Vt.IntArray.FromNumpy(np.flatnonzero(kind == code).astype(np.int32)),
                        "materialBind",
                        UsdGeom.Tokens.partition,
                    )
                pv = UsdGeom.PrimvarsAPI(mesh)
                rest = np.ascontiguousarray(frag.vertices, dtype=np.float32)
                pv.CreatePrimvar("rest", Sdf.ValueTypeNames.Point3fArray, UsdGeom.Tokens.vertex).Set(Vt.Vec3fArray.FromNumpy(rest))
                s = rig.switch_time[rig.fragment_slice(i)]
                ft = np.where(np.isposinf(s), NEVER, np.where(np.isneginf(s), anim.times[0], s)).astype(np.float32)
                pv.CreatePrimvar("fracture_time", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(Vt.FloatArray.FromNumpy(ft))
                st = np.ascontiguousarray(st_all[i].reshape(-1, 2), dtype=np.float32)
                pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying).Set(Vt.Vec2fArray.FromNumpy(st))
                pv.CreatePrimvar("piece", Sdf.ValueTypeNames.Int, UsdGeom.Tokens.constant).Set(int(frag.piece))
                points_attrs.append(mesh.CreatePointsAttr())
                extent_attrs.append(mesh.CreateExtentAttr())
                vel_attrs.append(mesh.CreateVelocitiesAttr() if velocities else None)
                slices.append(rig.fragment_slice(i))
            if velocities:
                stream = (
                    (k, t, x.astype(np.float32), np.stack([_extent(x[sl].astype(np.float32)) for sl in slices]), v.astype(np.float32))
                    for k, t, x, v in frames_with_velocity(rig, anim)
                )
            else:
                stream = ((k, t, x, e, None) for k, t, x, e in rig.frames_f32(anim))
            # Time samples go straight into the layer (Sdf), which skips the Usd layer
            # resolution per call; the arrays are copied into Vt arrays, so reusing the
            # evaluation buffer is safe.
            paths = [(a.GetPath(), e.GetPath(), v.GetPath() if v is not None else None) for a, e, v in zip(points_attrs, extent_attrs, vel_attrs)]
            for k, _t, x32, extents, v32 in stream:
                tc = codes[k]
                with Sdf.ChangeBlock():
                    for i, sl in enumerate(slices):
                        p_path, e_path, v_path = paths[i]
                        layer.SetTimeSample(p_path, tc, Vt.Vec3fArray.FromNumpy(x32[sl]))
                        layer.SetTimeSample(e_path, tc, Vt.Vec3fArray.FromNumpy(extents[i]))
                        if v32 is not None:
                            layer.SetTimeSample(v_path, tc, Vt.Vec3fArray.FromNumpy(v32[sl]))
                if progress is not None:
                    progress(k + 1, anim.frame_count)
            if not layer.Save():
                raise InputError(f"{target}: USD could not write the file")
        finally:
            stage = None
            layer = None
    return target


def _extent(p: np.ndarray) -> np.ndarray:
    """(2, 3) min and max corner of points (n, 3); column by column, which NumPy reduces ten
    times faster than along axis 0 of an (n, 3) array."""
    if not len(p):
        return np.zeros((2, 3), dtype=p.dtype)
    return np.array([[p[:, k].min() for k in range(3)], [p[:, k].max() for k in range(3)]], dtype=p.dtype)


def usd_problems(path: str | os.PathLike[str]) -> list[str]:
    """Every problem of a fracref USD file: mesh topology (``UsdGeom.Mesh.ValidateTopology``),
    subset families (``UsdGeom.Subset.ValidateFamily``), finite ``points`` and ``extent``
    matching them at every time sample. Empty when valid."""
    _, Usd, UsdGeom, _ = _pxr()
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        return [f"{path}: not a USD file"]
    problems = []
    if not stage.GetDefaultPrim():
        problems.append("no default prim")
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        idx = mesh.GetFaceVertexIndicesAttr().Get()
        cnt = mesh.GetFaceVertexCountsAttr().Get()
        pts = mesh.GetPointsAttr()
        times = pts.GetTimeSamples() or [Usd.TimeCode.Default()]
        n = len(pts.Get(times[0]))
        ok, why = UsdGeom.Mesh.ValidateTopology(idx, cnt, n)
        if not ok:
            problems.append(f"{prim.GetPath()}: topology: {why}")
        ok, why = UsdGeom.Subset.ValidateFamily(mesh, UsdGeom.Tokens.face, "materialBind")
        if not ok:
            problems.append(f"{prim.GetPath()}: subsets: {why}")
        ext = mesh.GetExtentAttr()
        if list(ext.GetTimeSamples()) != list(pts.GetTimeSamples()):
            problems.append(f"{prim.GetPath()}: extent is not sampled at every points sample")
        for t in pts.GetTimeSamples():
            p = np.asarray(pts.Get(t))
            e = np.asarray(ext.Get(t))
            if not np.isfinite(p).all():
                problems.append(f"{prim.GetPath()}: {int((~np.isfinite(p)).any(axis=1).sum())} points are not finite at time {t}")
                break
            if len(p) and not np.array_equal(e, _extent(p)):
                problems.append(f"{prim.GetPath()}: extent does not bound points at time {t}")
                break
    return problems
