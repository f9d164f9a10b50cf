"""Stage ⑦, USD: the animated fragments as one ``.usd`` / ``.usda`` / ``.usdc`` file.

Layout (standard ``UsdGeom`` schemas only, so usdview, Houdini and Blender read it)::

    /fracref                      Xform, the default prim
      /materials                  Scope: UsdPreviewSurface materials exterior, fracture
                                  (and one per material group of E, when E has several)
      /<name>                     Xform, one per object
        /fragment_000             Mesh: static topology, points + extent at every frame
          /exterior  /fracture    GeomSubset, family "materialBind", type "partition",
                                  bound to its material (UsdShade.MaterialBindingAPI)
        /fragment_001 ...

Per mesh: ``subdivisionScheme = "none"``; primvars ``rest`` (point3f[], vertex: the material
position, to texture the interior in 3-D), ``fracture_time`` (float[], vertex: the vertex's
switch time in seconds, :data:`NEVER` when it never switches, the first frame's time when it
follows its own piece from the start), ``st`` (texCoord2f[], faceVarying: E's UVs on exterior
faces, a box projection in material space elsewhere), ``piece`` (int, constant),
``displayColor`` (uniform, indexed: each face the colour of its material, for viewers without
shading) and ``normals`` (faceVarying, indexed, at every frame: E's normals where E has them,
else smooth within each face kind with crack edges and creases kept sharp; see
:mod:`.normals`); optionally ``velocities`` at every frame. Time code = time × fps, so ``timeCodesPerSecond`` is the fps.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..assemble import Fragments
from ..atomic import atomic_file
from ..errors import InputError
from ..lowres import LowresAnimation
from ..rig import Rig
from .normals import DEFAULT_CREASE_DEGREES, CornerNormals, NormalMotion
from .uv import corner_st

__all__ = ["NEVER", "USD_EXTENSIONS", "MaterialOptions", "parse_color", "usd_problems", "write_usd"]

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


MATERIALS_SCOPE = "/fracref/materials"

EXTERIOR_COLOR = (0.8, 0.8, 0.8)
FRACTURE_COLOR = (0.8, 0.35, 0.2)


def parse_color(text: str | tuple[float, float, float], what: str = "color") -> tuple[float, float, float]:
    """``"r g b"`` / ``"r,g,b"`` (0..1) or ``"#rrggbb"`` as a linear RGB triple."""
    if not isinstance(text, str):
        rgb = tuple(float(c) for c in text)
    elif text.strip().startswith("#") and len(text.strip()) == 7:
        h = text.strip()[1:]
        try:
            rgb = tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
        except ValueError:
            rgb = ()
    else:
        try:
            rgb = tuple(float(c) for c in re.split(r"[,\s]+", text.strip()) if c)
        except ValueError:
            rgb = ()
    if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
        raise InputError(f"{what} = {text!r}: give three numbers 0..1 (\"0.8 0.35 0.2\") or #rrggbb")
    return rgb  # type: ignore[return-value]


@dataclass(frozen=True)
class MaterialOptions:
    """The materials bound to the fragments' subsets."""

    exterior_color: tuple[float, float, float] = EXTERIOR_COLOR
    """Base colour of the ``exterior`` UsdPreviewSurface (and of E's material groups)."""
    fracture_color: tuple[float, float, float] = FRACTURE_COLOR
    """Base colour of the ``fracture`` UsdPreviewSurface."""
    exterior: str = ""
    """Path of an existing material prim to bind to the exterior faces instead (e.g. from a
    layer the user sublayers); empty writes and binds ``/fracref/materials/exterior``."""
    fracture: str = ""
    """The same for the fracture faces."""
    groups: tuple[str, ...] = ()
    """Names of E's material groups (OBJ ``usemtl``), when it has several."""
    face_group: np.ndarray | None = field(default=None, compare=False)
    """(E faces,) index into ``groups`` per E face, -1 for none; exterior faces from a group
    form a subset (and material) of that name."""

    @classmethod
    def from_surface(cls, surface, **kw) -> MaterialOptions:  # noqa: ANN001
        """Options with E's material groups (``Surface.material_names`` / ``face_material``)."""
        names = tuple(getattr(surface, "material_names", ()) or ())
        fm = getattr(surface, "face_material", None)
        if fm is None or len(names) < 2:
            return cls(**kw)
        return cls(groups=names, face_group=np.asarray(fm), **kw)


def _identifier(name: str, taken: set[str]) -> str:
    """A prim name from a material name: letters, digits and _, unique among ``taken``."""
    base = re.sub(r"[^A-Za-z0-9_]", "_", name) or "material"
    if base[0].isdigit():
        base = "_" + base
    out, k = base, 1
    while out in taken:
        out, k = f"{base}_{k}", k + 1
    taken.add(out)
    return out


def _check_material_path(path: str, what: str) -> str:
    Sdf = _pxr()[0]
    if path and not (Sdf.Path.IsValidPathString(path) and Sdf.Path(path).IsAbsolutePath() and Sdf.Path(path).IsPrimPath()):
        raise InputError(f"{what} = {path!r}: give the absolute path of a material prim, e.g. /Looks/stone")
    return path


def check_material_paths(mo: MaterialOptions) -> None:
    """Raise :class:`InputError` for a material path that is not an absolute prim path."""
    _check_material_path(mo.exterior, "material exterior")
    _check_material_path(mo.fracture, "material fracture")


def _define_materials(stage, specs: list[tuple[str, tuple[float, float, float]]]) -> dict[str, object]:  # noqa: ANN001
    """UsdPreviewSurface materials under :data:`MATERIALS_SCOPE`, by prim name."""
    from pxr import Gf, Sdf, UsdGeom, UsdShade

    UsdGeom.Scope.Define(stage, MATERIALS_SCOPE)
    out = {}
    for name, rgb in specs:
        mat = UsdShade.Material.Define(stage, f"{MATERIALS_SCOPE}/{name}")
        shader = UsdShade.Shader.Define(stage, f"{MATERIALS_SCOPE}/{name}/PreviewSurface")
        shader.CreateIdAttr("UsdPreviewSurface")
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*rgb))
        shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.6 if name != "fracture" else 0.85)
        shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
        mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
        out[name] = mat
    return out


def _bind(prim, target) -> None:  # noqa: ANN001
    """Bind ``target`` (a UsdShade.Material, or the path of a material prim) to ``prim``."""
    from pxr import Sdf, UsdShade

    api = UsdShade.MaterialBindingAPI.Apply(prim)
    if isinstance(target, str):
        api.GetDirectBindingRel().SetTargets([Sdf.Path(target)])
    else:
        api.Bind(target)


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


def _computed_ahead(it: Iterator) -> Iterator:
    """The items of ``it``, each computed on a worker thread while the caller still handles
    the one before: the frame's positions and normals (Rust, without the GIL) then overlap
    the USD writes of the previous frame (which hold it). The item before the one handed out
    must stay valid while the next is computed (double buffers)."""
    end = object()
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="fracref-usd") as pool:
        ahead = pool.submit(next, it, end)
        while True:
            item = ahead.result()
            if item is end:
                return
            ahead = pool.submit(next, it, end)
            yield item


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
    materials: MaterialOptions | None = None,
    normals: bool = True,
    crease_degrees: float = DEFAULT_CREASE_DEGREES,
    progress: Progress | None = None,
) -> Path:
    """Write the animated ``fragments`` (driven by ``rig`` over ``anim``) to ``path`` atomically.

    The format follows the extension (``.usda`` text, ``.usd`` / ``.usdc`` binary crate). A
    failure or an interruption leaves nothing at ``path`` (nor a temporary file).
    ``materials`` chooses the bound materials (default: the two UsdPreviewSurfaces);
    ``normals`` writes face-varying normals at every frame, with edges sharper than
    ``crease_degrees`` kept sharp.
    """
    Sdf, Usd, UsdGeom, Vt = _pxr()
    target = Path(path)
    ext = target.suffix.lower()
    if ext not in USD_EXTENSIONS:
        raise InputError(f"{target}: a USD file must end in {', '.join(USD_EXTENSIONS)}")
    if not Sdf.Path.IsValidIdentifier(name):
        raise InputError(f"name = {name!r}: a USD prim name is letters, digits and _, not starting with a digit")
    check_scene(fragments, rig, anim)
    mo = materials or MaterialOptions()
    ext_target = _check_material_path(mo.exterior, "material exterior")
    frac_target = _check_material_path(mo.fracture, "material fracture")
    exterior_rgb = parse_color(mo.exterior_color, "exterior colour")
    fracture_rgb = parse_color(mo.fracture_color, "fracture colour")
    axis, mpu, fps = stage_settings(anim, up_axis, meters_per_unit)
    codes = [time_code(float(t), fps) for t in anim.times]
    st_all = corner_st(fragments)
    corner_normals = CornerNormals.build(fragments, rig.offsets, crease_degrees=crease_degrees) if normals else None
    motion = NormalMotion(corner_normals, rig, anim) if corner_normals is not None else None
    # Subsets: 0 exterior, 1 fracture, 2 + g E's material group g.
    taken = {"exterior", "fracture"}
    group_names = [_identifier(g, taken) for g in mo.groups]
    subset_colors = np.array([exterior_rgb, fracture_rgb] + [exterior_rgb] * len(group_names), dtype=np.float32)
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
            own = [("exterior", exterior_rgb)] * (not ext_target) + [("fracture", fracture_rgb)] * (not frac_target)
            defined = _define_materials(stage, own + [(g, exterior_rgb) for g in group_names])
            targets = [ext_target or defined["exterior"], frac_target or defined["fracture"]] + [defined[g] for g in group_names]
            labels = ["exterior", "fracture", *group_names]
            UsdGeom.Xform.Define(stage, f"/fracref/{name}")
            points_attrs, extent_attrs, vel_attrs, slices, normal_attrs = [], [], [], [], []
            # Prims are defined through the Usd API (which needs change notices); the bulk
            # value writes below go in Sdf.ChangeBlocks.
            for i, frag in enumerate(fragments):
                mesh = UsdGeom.Mesh.Define(stage, f"/fracref/{name}/fragment_{i:03d}")
                faces = np.ascontiguousarray(frag.faces, dtype=np.int32)
                mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
                mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
                mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, dtype=np.int32)))
                mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.ravel()))
                code = _face_subset(frag, mo)
                for c, label in enumerate(labels):
                    rows = np.flatnonzero(code == c).astype(np.int32)
                    if c >= 2 and not len(rows):
                        continue
                    subset = UsdGeom.Subset.CreateGeomSubset(
                        mesh, label, UsdGeom.Tokens.face, Vt.IntArray.FromNumpy(rows), "materialBind", UsdGeom.Tokens.partition
                    )
                    _bind(subset.GetPrim(), targets[c])
                pv = UsdGeom.PrimvarsAPI(mesh)
                used = np.flatnonzero(np.bincount(code, minlength=len(labels)))
                lookup = np.zeros(len(labels), dtype=np.int32)
                lookup[used] = np.arange(len(used), dtype=np.int32)
                dc = pv.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.uniform)
                dc.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(subset_colors[used])))
                dc.SetIndices(Vt.IntArray.FromNumpy(lookup[code]))
                if corner_normals is not None:
                    nv = pv.CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.faceVarying)
                    nv.SetIndices(Vt.IntArray.FromNumpy(corner_normals.fragment_indices[i]))
                    normal_attrs.append(nv.GetAttr())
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
                stream = ((k, t, x, e, None) for k, t, x, e in rig.frames_f32(anim, buffers=2))
            # Each frame's normals are computed with its positions, ahead of its writes.
            stream = _computed_ahead(
                (k, t, x, e, v, motion.values(anim.frames[k], anim.times[k]) if motion is not None else None) for k, t, x, e, v in stream
            )
            # Time samples go straight into the layer (Sdf), which skips the Usd layer
            # resolution per call; the arrays are copied into Vt arrays, so reusing the
            # evaluation buffer is safe.
            paths = [(a.GetPath(), e.GetPath(), v.GetPath() if v is not None else None) for a, e, v in zip(points_attrs, extent_attrs, vel_attrs)]
            n_paths = [a.GetPath() for a in normal_attrs]
            n_slices = corner_normals.fragment_slices if corner_normals is not None else []
            pending = 0
            for k, _t, x32, extents, v32, nvals in stream:
                tc = codes[k]
                with Sdf.ChangeBlock():
                    for i, sl in enumerate(slices):
                        p_path, e_path, v_path = paths[i]
                        layer.SetTimeSample(p_path, tc, Vt.Vec3fArray.FromNumpy(x32[sl]))
                        layer.SetTimeSample(e_path, tc, Vt.Vec3fArray.FromNumpy(extents[i]))
                        if v32 is not None:
                            layer.SetTimeSample(v_path, tc, Vt.Vec3fArray.FromNumpy(v32[sl]))
                        if nvals is not None:
                            layer.SetTimeSample(n_paths[i], tc, Vt.Vec3fArray.FromNumpy(nvals[n_slices[i]]))
                # Saving a crate layer appends the new samples to the file and leaves them
                # there, read back lazily: memory holds a few frames, not the whole clip. A
                # text layer would be rewritten whole at every save, so it is saved once.
                pending += x32.nbytes * (2 if v32 is not None else 1) + (nvals.nbytes if nvals is not None else 0)
                if pending >= SAVE_BYTES and ext != ".usda":
                    if not layer.Save():
                        raise InputError(f"{target}: USD could not write the file")
                    pending = 0
                if progress is not None:
                    progress(k + 1, anim.frame_count)
            if not layer.Save():
                raise InputError(f"{target}: USD could not write the file")
        finally:
            stage = None
            layer = None
    return target


SAVE_BYTES = 32 << 20
"""Samples held in memory before they are saved (appended) to the crate file. The bunny case
(61 frames, 266 MiB of samples): peak RSS 671 → 437 MiB, at the speed of one save at the end
(saving every frame: 20 % slower)."""


def _face_subset(frag, mo: MaterialOptions) -> np.ndarray:  # noqa: ANN001
    """Per face its subset: 0 exterior, 1 fracture, 2 + g for an exterior face of E's group g."""
    kind = np.asarray(frag.face_kind).astype(np.int64)
    code = kind.copy()
    if mo.face_group is not None and mo.groups:
        fg = np.asarray(mo.face_group)
        ext = kind == 0
        src = np.asarray(frag.face_source)[ext]
        g = np.where((src >= 0) & (src < len(fg)), fg[np.clip(src, 0, len(fg) - 1)], -1)
        code[ext] = np.where(g >= 0, 2 + g, 0)
    return code


def _extent(p: np.ndarray) -> np.ndarray:
    """(2, 3) min and max corner of points (n, 3); column by column, which NumPy reduces ten
    times faster than along axis 0 of an (n, 3) array."""
    if not len(p):
        return np.zeros((2, 3), dtype=p.dtype)
    return np.array([[p[:, k].min() for k in range(3)], [p[:, k].max() for k in range(3)]], dtype=p.dtype)


def usd_problems(path: str | os.PathLike[str]) -> list[str]:
    """Every problem of a fracref USD file: mesh topology (``UsdGeom.Mesh.ValidateTopology``),
    subset families (``UsdGeom.Subset.ValidateFamily``), every material subset bound (to a
    Material, when the target is on the stage), normals indexed per face corner, finite
    ``points`` and ``extent`` matching them at every time sample. Empty when valid."""
    _, Usd, UsdGeom, _ = _pxr()
    from pxr import UsdShade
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
        for subset in UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, "materialBind"):
            targets = UsdShade.MaterialBindingAPI(subset.GetPrim()).GetDirectBindingRel().GetTargets()
            if not targets:
                problems.append(f"{subset.GetPath()}: binds no material")
            elif stage.GetPrimAtPath(targets[0]) and not stage.GetPrimAtPath(targets[0]).IsA(UsdShade.Material):
                problems.append(f"{subset.GetPath()}: bound to {targets[0]}, which is not a Material")
        nv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
        if nv and nv.IsDefined():
            ind = nv.GetIndices()
            if nv.GetInterpolation() != UsdGeom.Tokens.faceVarying or len(ind) != len(idx):
                problems.append(f"{prim.GetPath()}: normals must be faceVarying with one index per face corner")
            for t in nv.GetAttr().GetTimeSamples()[:1] + nv.GetAttr().GetTimeSamples()[-1:]:
                if len(ind) and int(np.max(ind)) >= len(nv.Get(t)):
                    problems.append(f"{prim.GetPath()}: normals indices exceed the values at time {t}")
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
