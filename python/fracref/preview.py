"""Offscreen previews of a fracref USD file: a PNG contact sheet or an MP4.

Rendering uses pyvista/VTK offscreen (EGL: no display, no GPU needed), from the optional extra
``pip install "fracref[preview]"``. Fracture (interior) faces are drawn in a different colour
from the exterior, on a ground plane, with one camera framing the whole animation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_file
from .errors import FracrefError, InputError

__all__ = ["PreviewUnavailable", "UsdAnimation", "read_usd_animation", "render_preview", "INSTALL_HINT"]

INSTALL_HINT = 'previews need the preview extra: pip install "fracref[preview]"'

EXTERIOR_RGB = (0.78, 0.74, 0.68)
FRACTURE_RGB = (0.85, 0.35, 0.20)
LOWRES_RGB = (0.45, 0.60, 0.80)


class PreviewUnavailable(FracrefError):
    """pyvista (the preview extra) is not installed."""


@dataclass(frozen=True)
class UsdMesh:
    """One mesh prim: static triangles (fan-split polygons), per-face fracture flag, points per frame."""

    path: str
    faces: np.ndarray
    fracture: np.ndarray
    points: list[np.ndarray]


@dataclass(frozen=True)
class UsdAnimation:
    """Every mesh of a stage sampled at its frames."""

    meshes: list[UsdMesh]
    times: np.ndarray
    up_axis: str
    fps: float

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box the camera frames: every mesh over every frame, ignoring the farthest 1% of
        points on each side (a few far-flung splinters must not shrink the object to a dot)."""
        pts = np.concatenate([p for m in self.meshes for p in m.points if len(p)])
        return np.percentile(pts, 1, axis=0), np.percentile(pts, 99, axis=0)


def _open_stage(path: Path):  # noqa: ANN202
    """The stage and its frame time codes (one per whole code from start to end)."""
    from pxr import Usd

    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # pxr raises Tf.ErrorException for unreadable layers
        raise InputError(f"{path}: not a readable USD file ({str(exc).strip().splitlines()[-1]})") from None
    if stage is None:
        raise InputError(f"{path}: not a readable USD file")
    if not stage.HasAuthoredTimeCodeRange():
        return stage, np.array([0.0])
    start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    return stage, np.arange(int(np.floor(start)), int(np.floor(end)) + 1, dtype=float)


def read_usd_animation(path: str | os.PathLike[str], frames: list[int] | None = None) -> UsdAnimation:
    """Read every ``UsdGeom.Mesh`` of a stage at the given frame indices (all by default).

    A face is a fracture face when it is in a GeomSubset named ``fracture``.
    """
    from pxr import Usd, UsdGeom

    path = Path(path)
    stage, codes = _open_stage(path)
    if frames is not None:
        bad = [f for f in frames if not 0 <= f < len(codes)]
        if bad:
            raise InputError(f"{path}: frame {bad[0]} is out of range; the file has frames 0..{len(codes) - 1}")
        codes = codes[frames]
    meshes = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        fracture_poly = np.zeros(len(counts), dtype=bool)
        for subset in UsdGeom.Subset.GetAllGeomSubsets(UsdGeom.Imageable(prim)):
            if subset.GetPrim().GetName() == "fracture":
                fracture_poly[np.asarray(subset.GetIndicesAttr().Get(), dtype=np.int64)] = True
        tris, flags, offset = [], [], 0
        for k, c in enumerate(counts):  # fan-split polygons (fracref writes triangles already)
            poly = indices[offset : offset + c]
            for j in range(1, c - 1):
                tris.append((poly[0], poly[j], poly[j + 1]))
                flags.append(fracture_poly[k])
            offset += c
        pts_attr = mesh.GetPointsAttr()
        points = [np.asarray(pts_attr.Get(Usd.TimeCode(t)), dtype=np.float64) for t in codes]
        faces = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
        meshes.append(UsdMesh(str(prim.GetPath()), faces, np.asarray(flags, dtype=bool), points))
    if not meshes:
        raise InputError(f"{path}: has no mesh to preview")
    fps = stage.GetTimeCodesPerSecond() or 24.0
    return UsdAnimation(meshes, codes / fps, str(UsdGeom.GetStageUpAxis(stage)), float(fps))


def _pyvista():
    try:
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
        import pyvista as pv
    except ImportError:
        raise PreviewUnavailable(INSTALL_HINT) from None
    pv.OFF_SCREEN = True
    return pv


def _poly(pv, points: np.ndarray, faces: np.ndarray):  # noqa: ANN001, ANN202
    cells = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
    return pv.PolyData(points, cells)


class _Scene:
    """A plotter with a ground plane and a fixed camera framing ``bounds``."""

    def __init__(self, pv, bounds, up_axis: str, size: tuple[int, int], shape=(1, 1)):  # noqa: ANN001
        self.pv = pv
        self.plotter = pv.Plotter(off_screen=True, window_size=size, shape=shape, border=False)
        self.plotter.set_background("white")
        lo, hi = bounds
        self.centre = (lo + hi) / 2
        self.radius = float(np.linalg.norm(hi - lo)) / 2 or 1.0
        self.up = np.array([0.0, 0.0, 1.0]) if up_axis == "Z" else np.array([0.0, 1.0, 0.0])
        self.ground_height = float(lo @ self.up)
        self.shape = shape

    def frame(self, layers: list[list[tuple[np.ndarray, np.ndarray, tuple]]], titles: list[str]) -> np.ndarray:
        """Render one frame. The scene (ground, meshes, camera) is built on the first call; later
        calls only move the points and retitle, since the topology is static."""
        p = self.plotter
        if not hasattr(self, "_polys"):
            self._polys: list[list] = []
            self._texts: list = []
            for view, layer in enumerate(layers):
                p.subplot(0, view)
                ground = self.pv.Plane(
                    center=self.centre - self.up * (self.centre @ self.up - self.ground_height),
                    direction=self.up,
                    i_size=self.radius * 6,
                    j_size=self.radius * 6,
                )
                p.add_mesh(ground, color=(0.93, 0.93, 0.93), show_edges=False)
                polys = []
                for points, faces, colour in layer:
                    poly = None
                    if len(faces):
                        actor = p.add_mesh(_poly(self.pv, points, faces), color=colour, smooth_shading=False)
                        poly = actor.mapper.dataset  # the plotter's own copy, which it draws
                    polys.append(poly)
                self._polys.append(polys)
                self._texts.append(p.add_text(" ", font_size=10, color="black"))
                side = np.cross(self.up, [1.0, 0.0, 0.0]) if abs(self.up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
                eye = self.centre + self.radius * (2.2 * side - 2.6 * np.cross(side, self.up) + 1.3 * self.up)
                p.camera_position = [tuple(eye), tuple(self.centre), tuple(self.up)]
        for view, (layer, title) in enumerate(zip(layers, titles)):
            for poly, (points, _, _) in zip(self._polys[view], layer):
                if poly is not None:
                    poly.points = points
                    poly.Modified()
            self._texts[view].SetText(2, title or " ")  # 2: the upper-left corner
        p.render()
        return np.asarray(p.screenshot(return_img=True))

    def close(self) -> None:
        self.plotter.close()


def _layers(anim: UsdAnimation, k: int) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    out = []
    for m in anim.meshes:
        pts = m.points[k]
        out.append((pts, m.faces[~m.fracture], EXTERIOR_RGB))
        out.append((pts, m.faces[m.fracture], FRACTURE_RGB))
    return out


def render_preview(
    usd_path: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    frames: list[int] | None = None,
    lowres=None,  # noqa: ANN001  (a fracref.lowres.LowresAnimation for --before-after)
    size: tuple[int, int] = (640, 480),
    columns: int = 4,
) -> Path:
    """Render ``usd_path`` to ``output``: ``.png`` (a contact sheet of ``frames``, default 8
    evenly spaced) or ``.mp4`` (every frame, or ``frames``). With ``lowres`` (a low-res
    animation), each image shows the low-res tets on the left and the refined result on the right.
    """
    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in (".png", ".mp4"):
        raise InputError(f"{output}: previews are .png (contact sheet) or .mp4")
    pv = _pyvista()
    total = len(_open_stage(Path(usd_path))[1])
    if frames is None:
        frames = sorted(set(np.linspace(0, total - 1, min(8, total)).round().astype(int).tolist())) if suffix == ".png" else list(range(total))
    anim = read_usd_animation(usd_path, frames=frames)
    lo, hi = anim.bounds()
    low_surface = None
    if lowres is not None:
        from .lowres.animation import LowresAnimation

        if not isinstance(lowres, LowresAnimation):
            raise InputError("lowres must be a LowresAnimation")
        low_surface = _tet_boundary(lowres.tets)
        low_frames = [np.asarray(lowres.frames[int(np.argmin(np.abs(lowres.times - t)))], dtype=np.float64) for t in anim.times]
        low = np.concatenate(low_frames)
        lo = np.minimum(lo, np.percentile(low, 1, axis=0))
        hi = np.maximum(hi, np.percentile(low, 99, axis=0))
    shape = (1, 2) if low_surface is not None else (1, 1)
    scene = _Scene(pv, (lo, hi), anim.up_axis, (size[0] * shape[1], size[1]), shape=shape)
    images = []
    try:
        for k in range(len(frames)):
            layers = [_layers(anim, k)]
            titles = [f"t = {anim.times[k]:.2f} s"]
            if low_surface is not None:
                layers.insert(0, [(low_frames[k], low_surface, LOWRES_RGB)])
                titles = [f"low-res  t = {anim.times[k]:.2f} s", "refined"]
            images.append(scene.frame(layers, titles))
    finally:
        scene.close()
    if suffix == ".png":
        from PIL import Image

        cols = min(columns, len(images))
        rows = -(-len(images) // cols)
        h, w = images[0].shape[:2]
        sheet = np.full((rows * h, cols * w, 3), 255, dtype=np.uint8)
        for i, img in enumerate(images):
            r, c = divmod(i, cols)
            sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = img[..., :3]
        with atomic_file(output, suffix=".png") as tmp:
            Image.fromarray(sheet).save(tmp, format="PNG")
    else:
        try:
            import imageio_ffmpeg
        except ImportError:
            raise PreviewUnavailable(INSTALL_HINT) from None
        fps = anim.fps
        with atomic_file(output, suffix=".mp4") as tmp:
            h, w = images[0].shape[:2]
            writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, quality=7, macro_block_size=16)
            writer.send(None)
            for img in images:
                writer.send(np.ascontiguousarray(img[..., :3]))
            writer.close()
    return output


def _tet_boundary(tets: np.ndarray) -> np.ndarray:
    """The boundary faces (outward) of a tet mesh, by node ids (separated pieces show their cracks)."""
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = tets[:, local].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.reshape(-1)] == 1]
