"""Offscreen previews of a fracref USD file: a PNG contact sheet or an MP4 of the animation,
and exploded views of the rest-pose fragments to judge the crack by.

Rendering uses pyvista/VTK offscreen (EGL: no display, no GPU needed), from the optional extra
``pip install "fracref[preview]"``. Fracture (interior) faces are drawn in a different colour
from the exterior. The animation stands on a gridded ground plane, the camera framed on the
object (:func:`frame_object`); the exploded view (:func:`render_exploded`) pulls the fragments
apart and adds close-ups of the largest; :func:`render_gallery` puts several refinements of one
animation side by side.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .atomic import atomic_file, check_writable
from .errors import FracrefError, InputError

__all__ = [
    "INSTALL_HINT",
    "PreviewUnavailable",
    "UsdAnimation",
    "frame_object",
    "lowres_rest_pieces",
    "read_rest_pieces",
    "read_usd_animation",
    "render_exploded",
    "render_gallery",
    "render_preview",
]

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

    def bodies(self) -> list[tuple[list[np.ndarray], float]]:
        """Each mesh as (its points per frame, its volume on the first frame)."""
        return [(m.points, max(_volume(m.points[0], m.faces), 0.0)) for m in self.meshes]


def _smooth(times: np.ndarray, values: np.ndarray, seconds: float) -> np.ndarray:
    """``values`` (#times × 3) smoothed over about ``seconds``: a Gaussian-weighted local linear
    fit, so the ends are not pulled towards the middle as a plain moving average would."""
    out = np.empty_like(values)
    for k, t in enumerate(times):
        dt = times - t
        w = np.exp(-0.5 * (dt / seconds) ** 2)
        A = np.stack([np.ones_like(dt), dt], axis=1) * np.sqrt(w)[:, None]
        coef, *_ = np.linalg.lstsq(A, values * np.sqrt(w)[:, None], rcond=None)
        out[k] = coef[0]
    return out


def _volume(points: np.ndarray, faces: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-oriented triangle mesh (divergence theorem)."""
    p = points[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0) if len(faces) else 0.0


@dataclass(frozen=True)
class Framing:
    """Where the clip's camera looks: ``focus`` (#frames × 3) per frame, one ``radius`` to fit,
    and the ground (the lowest point of the object over the clip, a plane under all of it)."""

    focus: np.ndarray
    radius: float
    ground_height: float
    ground_centre: np.ndarray
    ground_size: float
    tracking: bool


def frame_object(
    bodies: list[tuple[list[np.ndarray], float]],
    times: np.ndarray,
    up: np.ndarray,
    *,
    share: float = 0.9,
    focus: np.ndarray | None = None,
) -> Framing:
    """A camera framed on the object, not on the floor or on far-flung chips.

    ``bodies``: (points per frame, weight) — the fragments with their volumes. The object is the
    largest bodies holding ``share`` of the weight. The frames that matter are those where it
    still holds together (its box at most 1.6 × its first-frame size); the camera fits the object
    over those. The focus is the weighted centre of the object: fixed when that centre travels
    less than about the object's size over the clip (a drop), else following it, smoothed over
    0.05 s (a smash that sends the rock flying). Pieces that fly farther leave the picture.
    A given ``focus`` (#frames × 3) is kept; only the radius and the ground are fitted.
    """
    weights = np.array([w for _, w in bodies], dtype=np.float64)
    if weights.sum() <= 0:
        weights = np.array([float(len(p[0])) for p, _ in bodies])
    order = np.argsort(-weights, kind="stable")
    cum = np.cumsum(weights[order]) / weights.sum()
    kept = order[: int(np.searchsorted(cum, share - 1e-12)) + 1]
    n = len(times)
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    centre = np.zeros((n, 3))
    for i in kept:
        pts = bodies[i][0]
        for k in range(n):
            if len(pts[k]):
                lo[k] = np.minimum(lo[k], pts[k].min(axis=0))
                hi[k] = np.maximum(hi[k], pts[k].max(axis=0))
                centre[k] += weights[i] * pts[k].mean(axis=0)
    centre /= weights[kept].sum()
    size = np.linalg.norm(hi - lo, axis=1) / 2
    size0 = max(float(size[0]), 1e-12)
    matter = size <= 1.6 * size0
    matter[0] = True
    travel = float(np.linalg.norm(centre - centre[0], axis=1).max())
    tracking = travel > 2.0 * size0
    if focus is not None:
        focus = np.asarray(focus, dtype=np.float64)
    elif tracking:
        focus = _smooth(times, centre, 0.05)
    else:
        box_lo, box_hi = lo[matter].min(axis=0), hi[matter].max(axis=0)
        focus = np.repeat(((box_lo + box_hi) / 2)[None], n, axis=0)
    # The radius that holds the object around the focus on every frame that matters.
    radius = max(
        float(np.linalg.norm(bodies[i][0][k] - focus[k], axis=1).max())
        for i in kept
        for k in np.flatnonzero(matter)
        if len(bodies[i][0][k])
    ) or 1.0
    ground_height = float(min((p @ up).min() for i in kept for p in bodies[i][0] if len(p)))
    span_lo, span_hi = focus.min(axis=0), focus.max(axis=0)
    return Framing(
        focus=focus,
        radius=radius,
        ground_height=ground_height,
        ground_centre=(span_lo + span_hi) / 2,
        ground_size=float(np.linalg.norm(span_hi - span_lo)) + 40 * radius,  # to the horizon
        tracking=tracking,
    )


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
        faces, poly_of = _fan_split(counts, indices)
        pts_attr = mesh.GetPointsAttr()
        points = [np.asarray(pts_attr.Get(Usd.TimeCode(t)), dtype=np.float64) for t in codes]
        meshes.append(UsdMesh(str(prim.GetPath()), faces, fracture_poly[poly_of], points))
    if not meshes:
        raise InputError(f"{path}: has no mesh to preview")
    fps = stage.GetTimeCodesPerSecond() or 24.0
    return UsdAnimation(meshes, codes / fps, str(UsdGeom.GetStageUpAxis(stage)), float(fps))


def _fan_split(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polygons (``counts`` corners each, ``indices`` concatenated) as triangle fans: the
    triangles (#T × 3) and the polygon of each. fracref writes triangles; other tools may not."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    fans = np.maximum(counts - 2, 0)
    poly_of = np.repeat(np.arange(len(counts)), fans)
    j = np.arange(len(poly_of)) - np.repeat(np.cumsum(fans) - fans, fans) + 1  # 1 .. c-2 per polygon
    first = starts[poly_of]
    faces = np.stack([indices[first], indices[first + j], indices[first + j + 1]], axis=1)
    return faces.reshape(-1, 3).astype(np.int64), poly_of


def _pyvista():
    try:
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
        import pyvista as pv
    except ImportError:
        raise PreviewUnavailable(INSTALL_HINT) from None
    pv.OFF_SCREEN = True
    return pv


def _plotter(pv, size: tuple[int, int], supersample: float, **kwargs):  # noqa: ANN001, ANN202
    """An offscreen plotter for ``size`` images supersampled ``supersample`` × (see
    :func:`_shot`): its window that much larger, VTK's anti-aliasing off. Under the software
    rasteriser EGL falls back to, pyvista's default 8× MSAA took several times longer; 2×
    supersampling costs about 3/4 of VTK's SSAA pass at the same smoothness, 1.5× about 3/5."""
    big = (round(size[0] * supersample), round(size[1] * supersample))
    plotter = pv.Plotter(off_screen=True, window_size=big, **kwargs)
    plotter.disable_anti_aliasing()
    return plotter


def _shot(plotter, size: tuple[int, int]) -> np.ndarray:  # noqa: ANN001
    """Render ``plotter`` (from :func:`_plotter`) and filter the picture down to ``size``: RGB."""
    plotter.render()
    image = np.asarray(plotter.screenshot(return_img=True))[..., :3]
    if image.shape[1::-1] == tuple(size):
        return image
    from PIL import Image

    return np.asarray(Image.fromarray(np.ascontiguousarray(image)).resize(size, Image.Resampling.LANCZOS))


def _poly(pv, points: np.ndarray, faces: np.ndarray):  # noqa: ANN001, ANN202
    cells = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
    return pv.PolyData(points, cells)


class _Scene:
    """A plotter with a gridded ground plane and a camera that follows ``framing``, drawing
    ``size`` images supersampled ``supersample`` × (:func:`_plotter`)."""

    def __init__(self, pv, framing: Framing, up_axis: str, size: tuple[int, int], shape=(1, 1), supersample: float = 2.0):  # noqa: ANN001, E501
        self.pv = pv
        self.scale = supersample
        self.plotter = _plotter(pv, size, supersample, shape=shape, border=False)
        self.plotter.set_background("white")
        self.size = size
        self.framing = framing
        self.up = _up_vector(up_axis)
        side = np.cross(self.up, [1.0, 0.0, 0.0]) if abs(self.up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        view = 2.2 * side - 2.6 * np.cross(side, self.up) + 1.9 * self.up
        self.view = view / np.linalg.norm(view)
        self.distance = framing.radius / np.sin(np.radians(15.0)) * 1.12  # the default 30° view angle, room for the title

    def _ground(self):  # noqa: ANN202
        f = self.framing
        centre = f.ground_centre - self.up * (f.ground_centre @ self.up - f.ground_height)
        cells = int(min(400, max(8, f.ground_size / f.radius)))  # grid lines about one object radius apart
        return self.pv.Plane(center=centre, direction=self.up, i_size=f.ground_size, j_size=f.ground_size, i_resolution=cells, j_resolution=cells)

    def frame(self, k: int, layers: list[list[tuple[np.ndarray, np.ndarray, tuple]]], titles: list[str]) -> np.ndarray:
        """Render frame ``k``. The scene (ground, meshes) is built on the first call; later calls
        only move the points, the camera and the titles, since the topology is static."""
        p = self.plotter
        if not hasattr(self, "_polys"):
            self._polys: list[list] = []
            self._texts: list = []
            ground = self._ground()
            for view, layer in enumerate(layers):
                p.subplot(0, view)
                p.add_mesh(ground, color=(0.93, 0.93, 0.92), show_edges=True, edge_color=(0.84, 0.84, 0.83), line_width=self.scale)
                polys = []
                for points, faces, colour in layer:
                    poly = None
                    if len(faces):
                        actor = p.add_mesh(_poly(self.pv, points, faces), color=colour, smooth_shading=False)
                        poly = actor.mapper.dataset  # the plotter's own copy, which it draws
                    polys.append(poly)
                self._polys.append(polys)
                # A fixed-size text actor: a corner annotation would scale its font with the string.
                self._texts.append(
                    p.add_text(" ", font_size=round(9 * self.scale), color="black", position=(round(6 * self.scale), round((self.size[1] - 20) * self.scale)))
                )
        focus = self.framing.focus[k]
        eye = focus + self.distance * self.view
        for view, (layer, title) in enumerate(zip(layers, titles)):
            p.subplot(0, view)
            for poly, (points, _, _) in zip(self._polys[view], layer):
                if poly is not None:
                    poly.points = points
                    poly.Modified()
            p.camera_position = [tuple(eye), tuple(focus), tuple(self.up)]
            p.reset_camera_clipping_range()
            self._texts[view].SetInput(title or " ")
        return _shot(p, self.size)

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
    check_writable(output)
    pv = _pyvista()
    total = len(_open_stage(Path(usd_path))[1])
    if frames is None:
        frames = sorted(set(np.linspace(0, total - 1, min(8, total)).round().astype(int).tolist())) if suffix == ".png" else list(range(total))
    anim = read_usd_animation(usd_path, frames=frames)
    bodies = anim.bodies()
    low_surface = None
    if lowres is not None:
        from .lowres.animation import LowresAnimation

        if not isinstance(lowres, LowresAnimation):
            raise InputError("lowres must be a LowresAnimation")
        low_surface = _tet_boundary(lowres.tets)
        low_frames = [np.asarray(lowres.frames[int(np.argmin(np.abs(lowres.times - t)))], dtype=np.float64) for t in anim.times]
    up = _up_vector(anim.up_axis)
    framing = frame_object(bodies, anim.times, up)
    if low_surface is not None:  # the same camera for both views, fitting both
        low = frame_object(_lowres_bodies(lowres, low_frames), anim.times, up, focus=framing.focus)
        framing = replace(framing, radius=max(framing.radius, low.radius), ground_height=min(framing.ground_height, low.ground_height))
    shape = (1, 2) if low_surface is not None else (1, 1)
    # The clip's many frames at 1.5× supersampling, the contact sheet's few at 2×.
    scene = _Scene(pv, framing, anim.up_axis, (size[0] * shape[1], size[1]), shape=shape, supersample=2.0 if suffix == ".png" else 1.5)
    images = []
    try:
        for k in range(len(frames)):
            layers = [_layers(anim, k)]
            titles = [f"t = {anim.times[k]:.2f} s"]
            if low_surface is not None:
                layers.insert(0, [(low_frames[k], low_surface, LOWRES_RGB)])
                titles = [f"low-res  t = {anim.times[k]:.2f} s", "refined"]
            images.append(scene.frame(k, layers, titles))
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


def _lowres_bodies(lowres, frames: list[np.ndarray]) -> list[tuple[list[np.ndarray], float]]:  # noqa: ANN001
    """The low-res pieces as framing bodies: their nodes on each of ``frames``, their rest volume."""
    from .lowres import extract_crack

    crack = extract_crack(lowres)
    tets = np.asarray(lowres.tets)
    p = np.asarray(lowres.rest_positions, dtype=np.float64)[tets]
    vol = np.abs(np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))) / 6
    out = []
    for piece in range(crack.piece_count):
        nodes = np.unique(tets[crack.tet_piece == piece])
        out.append(([f[nodes] for f in frames], float(vol[crack.tet_piece == piece].sum())))
    return out


def _tet_boundary(tets: np.ndarray) -> np.ndarray:
    """The boundary faces (outward) of a tet mesh, by node ids (separated pieces show their cracks)."""
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = tets[:, local].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.reshape(-1)] == 1]


# ---------------------------------------------------------------------------------------- exploded


@dataclass(frozen=True)
class RestPiece:
    """One piece in material space, ready to draw: a closed mesh, its fracture faces flagged.

    ``points``: #V × 3 rest positions; ``faces``: #F × 3, counter-clockwise seen from outside;
    ``fracture``: #F bools; ``piece``: the low-res piece it belongs to (-1 when unknown).
    """

    points: np.ndarray
    faces: np.ndarray
    fracture: np.ndarray
    piece: int

    @property
    def volume(self) -> float:
        """Enclosed volume (positive for an outward-oriented closed mesh)."""
        return _volume(self.points, self.faces)

    @property
    def centroid(self) -> np.ndarray:
        """Volume centroid (the vertex mean when the mesh encloses no volume)."""
        p = self.points[self.faces]
        v = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0
        total = v.sum()
        if abs(total) < 1e-30:
            return self.points.mean(axis=0)
        return (v[:, None] * p.sum(axis=1) / 4.0).sum(axis=0) / total

    def fracture_area(self) -> float:
        return float(_areas(self.points, self.faces[self.fracture]).sum())


def _areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = points[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def read_rest_pieces(path: str | os.PathLike[str]) -> tuple[list[RestPiece], str]:
    """The fragments of a fracref USD file in their rest pose (the ``rest`` primvar; the first
    frame's points for a mesh without one), and the stage's up axis."""
    from pxr import Usd, UsdGeom

    path = Path(path)
    stage, _ = _open_stage(path)
    anim = read_usd_animation(path, frames=[0])
    pieces = []
    for m in anim.meshes:
        prim = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(m.path))
        rest, piece = m.points[0], -1
        pv_rest = prim.GetPrimvar("rest")
        if pv_rest and pv_rest.HasValue():
            values = np.asarray(pv_rest.Get(Usd.TimeCode.Default()), dtype=np.float64)
            if values.shape == rest.shape:
                rest = values
        pv_piece = prim.GetPrimvar("piece")
        if pv_piece and pv_piece.HasValue():
            piece = int(pv_piece.Get())
        pieces.append(RestPiece(rest, m.faces, m.fracture, piece))
    return pieces, anim.up_axis


def lowres_rest_pieces(lowres) -> list[RestPiece]:  # noqa: ANN001
    """The pieces of a low-res animation (tets joined through intact faces, as the pipeline's
    stage ① numbers them) in the rest pose: each piece's boundary, its faces that were interior
    at rest (the low-res crack, slits included) flagged as fracture."""
    from .lowres import extract_crack

    crack = extract_crack(lowres)
    rest = np.asarray(lowres.rest_positions, dtype=np.float64)
    # Twins share their rest position exactly: one id per rest point finds the faces interior at rest.
    _, rest_id = np.unique(rest, axis=0, return_inverse=True)
    rest_id = rest_id.reshape(-1)
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    tets = np.asarray(lowres.tets, dtype=np.int64)
    faces = tets[:, local].reshape(-1, 3)
    face_tet = np.repeat(np.arange(len(tets)), 4)
    _, inv, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    boundary = counts[inv.reshape(-1)] == 1  # in the final (duplicated) topology
    _, rinv, rcounts = np.unique(np.sort(rest_id[faces], axis=1), axis=0, return_inverse=True, return_counts=True)
    interior_at_rest = rcounts[rinv.reshape(-1)] == 2
    pieces = []
    for p in range(crack.piece_count):
        keep = boundary & (crack.tet_piece[face_tet] == p)
        f = faces[keep]
        used, local_f = np.unique(f, return_inverse=True)
        pieces.append(RestPiece(rest[used], local_f.reshape(-1, 3), interior_at_rest[keep], p))
    return pieces


def _main_fracture_direction(piece: RestPiece) -> np.ndarray:
    """The outward normal of the piece's largest roughly flat fracture region: the direction
    that sees the most fracture area nearly face-on (a sharp lobe, so one face wins over the
    average of several)."""
    faces = piece.faces[piece.fracture]
    p = piece.points[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area = np.linalg.norm(n, axis=1)
    ok = area > 0
    n, area = n[ok] / area[ok, None], area[ok]
    if not len(n):
        return np.array([0.0, 0.0, 1.0])
    candidates = n[np.argsort(-area, kind="stable")[:256]]
    score = (area[None, :] * np.clip(candidates @ n.T, 0.0, None) ** 8).sum(axis=1)
    d = candidates[int(np.argmax(score))]
    near = n @ d > np.cos(np.radians(35.0))
    d = (area[near, None] * n[near]).sum(axis=0)
    return d / np.linalg.norm(d)


def _facing_fracture_points(piece: RestPiece, direction: np.ndarray) -> np.ndarray:
    """The corners of ``piece``'s fracture faces whose normals lie within 70° of ``direction``
    (all its points when there are none)."""
    faces = piece.faces[piece.fracture]
    p = piece.points[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    norm = np.linalg.norm(n, axis=1)
    facing = (n @ direction) > np.cos(np.radians(70.0)) * np.maximum(norm, 1e-300)
    return p[facing].reshape(-1, 3) if facing.any() else piece.points


def _up_vector(up_axis: str) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0]) if up_axis == "Z" else np.array([0.0, 1.0, 0.0])


def _merged(pieces: list[RestPiece], offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One mesh of all ``pieces``, each moved by its row of ``offsets``: points, faces, fracture."""
    pts, fcs, frac, base = [], [], [], 0
    for piece, off in zip(pieces, offsets):
        pts.append(piece.points + off)
        fcs.append(piece.faces + base)
        frac.append(piece.fracture)
        base += len(piece.points)
    return np.concatenate(pts), np.concatenate(fcs), np.concatenate(frac)


class _Panel:
    """One offscreen view with studio lighting: a raking key light from the upper left of the
    camera (it moves with the camera, so facets read from any side), a soft fill and ambient."""

    def __init__(self, pv, size: tuple[int, int]):  # noqa: ANN001
        self.pv = pv
        self.size = size
        self.plotter = _plotter(pv, size, 2.0, lighting="none")
        self.plotter.set_background((0.99, 0.99, 0.98), top=(0.86, 0.89, 0.93))
        for position, intensity in (((-1.0, 1.2, 0.8), 0.8), ((1.0, -0.3, 1.0), 0.45), ((0.2, 0.5, -1.0), 0.25)):
            self.plotter.add_light(pv.Light(position=position, light_type="camera light", intensity=intensity))

    def add(self, points: np.ndarray, faces: np.ndarray, fracture: np.ndarray, *, exterior_opacity: float = 1.0) -> None:
        """Draw a mesh: fracture faces opaque, exterior faces with ``exterior_opacity`` (below 1
        shows fracture faces inside the piece, partial cracks, through its skin)."""
        # (No depth peeling: under EGL it drops translucent surfaces altogether.)
        # A translucent skin shows only its front faces: one veil over the crack, not a stack.
        for mask, colour, opacity in ((~fracture, EXTERIOR_RGB, exterior_opacity), (fracture, FRACTURE_RGB, 1.0)):
            if mask.any():
                self.plotter.add_mesh(
                    _poly(self.pv, points, faces[mask]), color=colour, smooth_shading=False, opacity=opacity,
                    culling="back" if opacity < 1.0 else None,
                    ambient=0.28, diffuse=0.8, specular=0.12, specular_power=12,
                )

    def look(self, points: np.ndarray, direction: np.ndarray, up: np.ndarray, margin: float = 0.12) -> None:
        """Look from ``direction`` (towards the eye) at ``points`` (#P × 3), as close as the view
        holds them all: each side of the picture fitted to the points' perspective extent."""
        direction = direction / np.linalg.norm(direction)
        if abs(direction @ up) > 0.95:  # looking along the up axis: any perpendicular up will do
            up = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        right = np.cross(up, direction)
        right /= np.linalg.norm(right)
        vertical = np.cross(direction, right)
        angle = 30.0
        self.plotter.camera.view_angle = angle
        w, h = self.plotter.window_size
        tan_v = np.tan(np.radians(angle / 2)) / (1 + margin)
        tan_h = tan_v * w / h
        centre = points.mean(axis=0)
        q = points - centre
        x, y, z = q @ right, q @ vertical, q @ direction
        # Aim at the middle of the points' extent, then back off until every point is inside.
        aim = centre + right * (x.max() + x.min()) / 2 + vertical * (y.max() + y.min()) / 2
        q = points - aim
        x, y, z = q @ right, q @ vertical, q @ direction
        distance = float(max((z + np.abs(x) / tan_h).max(), (z + np.abs(y) / tan_v).max()))
        distance = max(distance, 1e-9 + float(z.max()))
        self.plotter.camera_position = [tuple(aim + direction * distance), tuple(aim), tuple(vertical)]
        self.plotter.reset_camera_clipping_range()

    def image(self) -> np.ndarray:
        img = _shot(self.plotter, self.size)
        self.plotter.close()
        return img


def _overview_direction(up: np.ndarray) -> np.ndarray:
    side = np.array([1.0, 0.0, 0.0])
    front = np.cross(up, side)  # +z for a Y-up stage, -y for Z-up
    return 0.8 * side + 1.3 * front + 0.9 * up


def _check_exploded(output: Path, spread: float, close_ups: int) -> None:
    if output.suffix.lower() != ".png":
        raise InputError(f"{output}: the exploded view is a .png")
    if not spread >= 0:
        raise InputError(f"spread {spread}: give a number >= 0 (0 draws the pieces in place)")
    if not 0 <= close_ups <= 8:
        raise InputError(f"close-ups {close_ups}: give 0 to 8")
    check_writable(output)  # before rendering, not after


def _lowres_pieces_of(lowres) -> list[RestPiece]:  # noqa: ANN001
    from .lowres.animation import LowresAnimation

    if not isinstance(lowres, LowresAnimation):
        raise InputError("lowres must be a LowresAnimation")
    return lowres_rest_pieces(lowres)


@dataclass
class _Views:
    """Several versions of one fractured object (low-res, refined with some strength…) drawn the
    same way: one explosion centre and spread, one overview scale, and the same close-up camera
    for each piece in every version. The ``reference`` version picks the centre, the pieces to
    close up (largest first) and the direction each close-up looks from."""

    versions: list[list[RestPiece]]
    up: np.ndarray
    spread: float
    reference: int = 0

    def __post_init__(self) -> None:
        ref = self.versions[self.reference]
        self.volumes = np.array([max(p.volume, 0.0) for p in ref])
        centroids = np.array([p.centroid for p in ref])
        weights = self.volumes if self.volumes.sum() > 0 else np.ones(len(ref))
        self.centre = (weights[:, None] * centroids).sum(axis=0) / weights.sum()
        self.meshes = [_merged(v, np.array([self.spread * (p.centroid - self.centre) for p in v])) for v in self.versions]
        self.all_points = np.concatenate([m[0] for m in self.meshes])

    def overview(self, pv, version: int, size: tuple[int, int]) -> np.ndarray:  # noqa: ANN001
        panel = _Panel(pv, size)
        panel.add(*self.meshes[version])
        panel.look(self.all_points, _overview_direction(self.up), self.up)
        return panel.image()

    def largest(self, count: int) -> list[int]:
        """Indices (in the reference) of the ``count`` largest pieces that have fracture faces."""
        ref = self.versions[self.reference]
        order = np.argsort(-self.volumes, kind="stable")
        return [int(i) for i in order if ref[i].fracture.any()][:count]

    def close_ups(self, pv, index: int, size: tuple[int, int]) -> list[np.ndarray | None]:  # noqa: ANN001
        """Reference piece ``index`` and its namesakes (same low-res piece) in every version, each
        alone, from one camera facing the reference's main fracture face; None where a version
        has no such piece."""
        ref = self.versions[self.reference][index]
        d = _main_fracture_direction(ref)
        # Turn a little off face-on (sideways, then down) so the key light rakes across the relief.
        tilt = np.cross(self.up, d)
        view = d + 0.35 * (tilt / (np.linalg.norm(tilt) or 1.0)) + 0.25 * self.up
        same = [next((p for p in v if p.piece == ref.piece), None) if ref.piece >= 0 else None for v in self.versions]
        same[self.reference] = ref
        # Fit the fracture faces that look towards the camera, in every version: a chip's dent
        # in a big piece fills the picture instead of being lost in the piece's outline.
        fit = np.concatenate([_facing_fracture_points(p, d) for p in same if p is not None])
        images: list[np.ndarray | None] = []
        for p in same:
            if p is None:
                images.append(None)
                continue
            panel = _Panel(pv, size)
            panel.add(p.points, p.faces, p.fracture, exterior_opacity=0.5)
            panel.look(fit, view, self.up, margin=0.25)
            images.append(panel.image())
        return images

    def share(self, index: int) -> float:
        return float(self.volumes[index] / (self.volumes.sum() or 1.0))


def _titled(image: np.ndarray | None, title: str, size: tuple[int, int], tile: tuple[int, int] | None = None) -> np.ndarray:
    """``image`` (or a blank ``size`` tile) with ``title`` in its upper-left corner, lettered
    for a ``tile`` (default ``size``) so every title of a sheet has one size."""
    from PIL import Image, ImageDraw

    if image is None:
        image = _blank(size[1], size[0])
    pil = Image.fromarray(np.ascontiguousarray(image))
    ImageDraw.Draw(pil).text((8, 6), title, fill=(0, 0, 0), font=_font(max(12, min(tile or size) // 22)))
    return np.asarray(pil)


def _font(pixels: int):  # noqa: ANN202
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=pixels)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        return ImageFont.load_default()


def render_exploded(
    usd_path: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    lowres=None,  # noqa: ANN001  (a fracref.lowres.LowresAnimation: the unrefined crack beside)
    spread: float = 0.6,
    close_ups: int = 4,
    size: tuple[int, int] = (640, 480),
) -> Path:
    """An exploded view of a fracref result, written to ``output`` (``.png``).

    The rest-pose fragments move apart from their common (volume) centre, each by ``spread`` ×
    its centroid's offset from that centre; fracture faces in :data:`FRACTURE_RGB`, exterior in
    :data:`EXTERIOR_RGB`. Beside the overview (twice ``size``), ``close_ups`` tiles of ``size``:
    the k-th largest fragment alone, seen facing its main fracture face, framed on the fracture
    faces that face the camera, its exterior translucent (so partial cracks inside show). With ``lowres``, the
    low-res tet pieces are drawn the same way (same centre, same spread, same close-up cameras)
    above the refined ones: before and after.
    """
    output = Path(output)
    _check_exploded(output, spread, close_ups)
    pv = _pyvista()
    pieces, up_axis = read_rest_pieces(usd_path)
    versions = [pieces] if lowres is None else [_lowres_pieces_of(lowres), pieces]
    views = _Views(versions, _up_vector(up_axis), spread, reference=len(versions) - 1)
    w, h = size
    n_frac = int(sum(p.fracture.any() for p in pieces))
    title = f"refined: {len(pieces)} fragments, {n_frac} with fracture faces (exploded x {spread:g})"
    big = (2 * w, 2 * h)
    overviews = [_titled(views.overview(pv, len(versions) - 1, big), title, big, size)]
    if lowres is not None:
        low_title = f"low-res: {len(versions[0])} pieces (exploded x {spread:g})"
        overviews.insert(0, _titled(views.overview(pv, 0, big), low_title, big, size))
    columns = []  # per close-up: [low-res tile,] refined tile
    for rank, i in enumerate(views.largest(close_ups), start=1):
        label = f"#{rank} largest: {100 * views.share(i):.0f}% of the volume"
        images = views.close_ups(pv, i, size)
        if lowres is None:
            columns.append([_titled(images[0], label, size)])
        else:
            low_title = f"#{rank} low-res" if images[0] is not None else f"#{rank}: no low-res piece"
            columns.append([_titled(images[0], low_title, size), _titled(images[1], label + " (refined)", size)])
    if lowres is None:
        cols = -(-len(columns) // 2)
        sheet = _blank(2 * h, 2 * w + cols * w)
        sheet[:, : 2 * w] = overviews[0]
        for k, (tile,) in enumerate(columns):
            col, row = divmod(k, 2)
            sheet[row * h : (row + 1) * h, 2 * w + col * w : 2 * w + (col + 1) * w] = tile
    else:
        sheet = _blank(2 * h + (2 * h if columns else 0), max(4 * w, len(columns) * w))
        sheet[: 2 * h, : 2 * w] = overviews[0]
        sheet[: 2 * h, 2 * w : 4 * w] = overviews[1]
        for k, (a, b) in enumerate(columns):
            sheet[2 * h : 3 * h, k * w : (k + 1) * w] = a
            sheet[3 * h : 4 * h, k * w : (k + 1) * w] = b
    _save_png(sheet, output)
    return output


def render_gallery(
    results: list[tuple[str, str | os.PathLike[str]]],
    output: str | os.PathLike[str],
    *,
    lowres=None,  # noqa: ANN001  (a fracref.lowres.LowresAnimation: the first column, and the cameras)
    spread: float = 0.5,
    close_ups: int = 2,
    size: tuple[int, int] = (480, 400),
) -> Path:
    """Several refinements of one low-res animation side by side, written to ``output`` (.png).

    ``results``: (title, USD file) per column. Each column shows its exploded rest pose and
    close-ups of the ``close_ups`` largest pieces, every column with the same cameras (so rock,
    wood, marble… compare crack for crack). With ``lowres``, the low-res pieces come first and
    choose the cameras; else the first result does.
    """
    output = Path(output)
    _check_exploded(output, spread, close_ups)
    if not results:
        raise InputError("give at least one result to show")
    pv = _pyvista()
    titles, versions, up_axis = [], [], "Y"
    for title, path in results:
        pieces, up_axis = read_rest_pieces(path)
        titles.append(title)
        versions.append(pieces)
    if lowres is not None:
        titles.insert(0, "low-res")
        versions.insert(0, _lowres_pieces_of(lowres))
    views = _Views(versions, _up_vector(up_axis), spread, reference=0)
    w, h = size
    rows = [[_titled(views.overview(pv, v, size), f"{titles[v]}: {len(versions[v])} pieces", size) for v in range(len(versions))]]
    for rank, i in enumerate(views.largest(close_ups), start=1):
        images = views.close_ups(pv, i, size)
        rows.append([_titled(img, f"{titles[v]}: #{rank} largest", size) for v, img in enumerate(images)])
    sheet = _blank(len(rows) * h, len(versions) * w)
    for r, row in enumerate(rows):
        for c, tile in enumerate(row):
            sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = tile
    _save_png(sheet, output)
    return output


def _blank(height: int, width: int) -> np.ndarray:
    return np.full((height, width, 3), 255, dtype=np.uint8)


def _save_png(image: np.ndarray, output: Path) -> None:
    from PIL import Image

    with atomic_file(output, suffix=".png") as tmp:
        Image.fromarray(image).save(tmp, format="PNG")  # optimize=True: 7 % smaller, 10× slower
