"""Every mesh of the shared mesh folder through the pipeline as a new user runs it, with --repair.

    python bench/meshes.py [--only NAME ...] [--tets 900] [--budget 6000]

Per mesh: the drop scenario with ~900 tets (``fracref simulate --repair``), refined with the rock
field to 6,000 crack vertices (``fracref refine --repair``), exported to USD and read back by
the shared ``verify_usd.py`` (closed, winding, volumes, gap, zero-area faces). Prints one row per
mesh — accepted as it is or repaired (what), fragments, validity, zero-area faces, time — and
writes bench/results/meshes.json. For a mesh accepted as it is, ``untouched`` says that
``repair=True`` hands the pipeline the very same surface (so the fragments are the same with
and without it; the pipeline is deterministic). For a self-intersecting mesh, the repaired
volume is compared with manifold3d's union of the file's closed shells.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MESHES, print_table, write_json  # noqa: E402

from fracref.config import Settings  # noqa: E402
from fracref.lowres import save_lowres  # noqa: E402
from fracref.pipeline import refine  # noqa: E402
from fracref.sim import simulate  # noqa: E402
from fracref.surface import SUFFIXES, TET_SUFFIXES, Surface, load_surface  # noqa: E402

TOOLS = MESHES.parent.parent / "tools"


def kinds(surface: Surface) -> list[str]:
    """The defects of a mesh as read (short names)."""
    problems = surface.problems(self_intersections=True)
    out = []
    for p in problems:
        for key, name in (("only one face", "open"), ("three or more", "non-manifold edge"), ("single point", "non-manifold vertex"),
                          ("disagree", "inconsistent winding"), ("point inward", "inward"), ("intersect each other", "self-intersecting"),
                          ("degenerate", "degenerate faces")):
            if key in p:
                out.append(name)
    return out or (["problem"] if problems else [])


def union_volume(surface: Surface) -> float | None:
    """manifold3d's union of the closed, manifold shells of ``surface`` (None if any is not)."""
    import manifold3d as m3
    import trimesh

    mesh = trimesh.Trimesh(surface.vertices, surface.faces, process=False)
    parts = []
    for comp in trimesh.graph.connected_components(mesh.face_adjacency, nodes=np.arange(len(mesh.faces))):
        F = surface.faces[np.sort(comp)]
        used, inv = np.unique(F, return_inverse=True)
        shell = Surface.from_arrays(surface.vertices[used], inv.reshape(-1, 3)).outward()
        if shell.problems():
            return None
        m = m3.Manifold(m3.Mesh64(vert_properties=np.ascontiguousarray(shell.vertices), tri_verts=np.ascontiguousarray(shell.faces, dtype=np.uint64)))
        if m.status() != m3.Error.NoError:
            return None
        parts.append(m)
    return float(m3.Manifold.batch_boolean(parts, m3.OpType.Add).volume())


def run(path: Path, tets: int, budget: int, folder: Path) -> dict:
    row: dict = {"mesh": path.name}
    raw = load_surface(path, validate=False)
    row["defects"] = kinds(raw) if path.suffix.lower() not in TET_SUFFIXES else []
    start = time.perf_counter()
    try:
        repaired = load_surface(path, repair=True)
        plain = load_surface(path, validate=False).outward()
        row["untouched"] = bool(np.array_equal(plain.vertices, repaired.vertices) and np.array_equal(plain.faces, repaired.faces))
        row["repair_notes"] = list(repaired.notes)
        row["fill_faces"] = 0 if repaired.fill is None else int(repaired.fill.sum())
        if "self-intersecting" in row["defects"]:
            # Closed shells in the file: manifold3d's union of them (for one shell crossing
            # itself, its signed volume: a fold-over counts twice or negatively there).
            ref = union_volume(raw)
            row["union_volume"] = ref
            row["repaired_volume"] = repaired.volume()
            row["union_relative_difference"] = None if ref is None else abs(repaired.volume() - ref) / abs(ref)
        lowres = folder / (path.stem + ".lowres.npz")
        # A tet mesh is simulated as it is (--tets does not apply); its small tets need more substeps.
        substeps = 80 if path.suffix.lower() in TET_SUFFIXES else None
        anim = simulate(str(path), scenario="drop", tets=tets, repair=True, substeps=substeps)
        row["substeps"] = substeps
        save_lowres(anim, lowres)
        row["tets"] = anim.tet_count
        settings = Settings()
        settings.strength.preset = "rock"
        settings.refine.vertex_budget = budget
        settings.output.usd = str(folder / (path.stem + ".usdc"))
        result = refine(lowres, surface=str(path), settings=settings, repair=True)
        v = result.report["validation"]
        row.update(
            fragments=result.report["fragments"],
            crack_vertices=result.report["crack_vertices"],
            problems=v["problems"],
            volume_relative_error=v["volume_relative_error"],
            max_gap_before_fracture=v["max_gap_before_fracture"],
            crack_intersecting_pairs=v["crack_intersecting_pairs"],
        )
        check = subprocess.run([sys.executable, str(TOOLS / "verify_usd.py"), settings.output.usd, "--min-fragments", "1"], capture_output=True, text=True, check=False)
        try:  # it prints its JSON and exits 1 when it found problems
            verified = json.loads(check.stdout)
        except json.JSONDecodeError:
            verified = {"problems": [check.stderr.strip()[-300:] or "verify_usd.py printed nothing"]}
        row["verify_usd"] = {k: verified.get(k) for k in ("problems", "degenerate_faces", "fragments", "volume_sum") if k in verified}
        row["zero_area_faces"] = int(verified.get("degenerate_faces", 0) or 0)
        row["valid"] = not v["problems"] and v["max_gap_before_fracture"] == 0.0 and v["crack_intersecting_pairs"] == 0 and not verified.get("problems")
    except Exception as exc:  # a bench reports failures instead of stopping
        row["error"] = f"{type(exc).__name__}: {exc}"[:400]
        row["valid"] = False
    row["seconds"] = time.perf_counter() - start
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="mesh file names (default: every mesh in the folder)")
    ap.add_argument("--tets", type=int, default=900)
    ap.add_argument("--budget", type=int, default=6000)
    args = ap.parse_args()
    if not MESHES.is_dir():
        sys.exit(f"{MESHES}: no mesh folder (set FRACREF_MESHES)")
    paths = sorted(p for p in MESHES.iterdir() if p.suffix.lower() in SUFFIXES + TET_SUFFIXES)
    if args.only:
        paths = [p for p in paths if p.name in set(args.only)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for p in paths:
            row = run(p, args.tets, args.budget, Path(tmp))
            rows.append(row)
            status = "accepted" if not row["defects"] or row["defects"] == ["inward"] else "repaired (" + ", ".join(row["defects"]) + ")"
            print(f"{p.name}: {status}; {row.get('fragments', '-')} fragments; valid {row['valid']}; "
                  f"zero-area {row.get('zero_area_faces', '-')}; {row['seconds']:.1f} s" + (f"; {row['error']}" if "error" in row else ""), flush=True)
    table = []
    for r in rows:
        status = "accepted" if not r["defects"] else ("turned outward" if r["defects"] == ["inward"] else "repaired: " + ", ".join(r["defects"]))
        union = r.get("union_relative_difference")
        table.append([r["mesh"], status, r.get("fragments", "-"), "yes" if r["valid"] else "NO", r.get("zero_area_faces", "-"),
                      "-" if union is None else f"{union:.1e}", r.get("untouched", "-"), f"{r['seconds']:.1f}"])
    print_table(f"Shared meshes, drop ~{args.tets} tets, rock, {args.budget} crack vertices, --repair",
                ["mesh", "input", "fragments", "valid", "zero-area", "vs union", "untouched", "s"], table)
    valid = sum(r["valid"] for r in rows)
    print(f"{valid}/{len(rows)} valid; zero-area faces in all: {sum(r.get('zero_area_faces', 0) for r in rows)}")
    if args.only:  # update those rows of an earlier full run
        from common import RESULTS

        try:
            earlier = json.loads((RESULTS / "meshes.json").read_text())["meshes"]
        except (OSError, ValueError, KeyError):
            earlier = []
        redone = {r["mesh"] for r in rows}
        rows = sorted([r for r in earlier if r["mesh"] not in redone] + rows, key=lambda r: r["mesh"])
    out = write_json("meshes", {"tets": args.tets, "vertex_budget": args.budget, "strength": "rock", "scenario": "drop", "meshes": rows})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
