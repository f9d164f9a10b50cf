"""A real client opens fracref's output: Blender (the ``bpy`` module) imports the USD and we
report what an artist sees: mesh objects, the frame range, whether the fragments move between
the first and the last frame (the MeshSequenceCache animation), their material slots and
normals. Writes bench/results/blender_import.json.

    FRACREF_BPY_PYTHON=/path/to/python-with-bpy python bench/blender_import.py [OUT.usd]

Without a USD, a small demo scene (builtin:clay, 600 tets, 8,000 crack vertices, 1 s) is made
first. Without ``FRACREF_BPY_PYTHON`` (a Python where ``import bpy`` works, e.g. a venv with
``pip install bpy``, which pins its own numpy) the check is skipped. Exits 1 when Blender
shows no animated fragment or a fragment without its two material slots.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

# Runs inside Blender's Python: argv[1] is the USD.
BPY_SCRIPT = r'''
import json, sys
import bpy

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=sys.argv[1])
scene = bpy.context.scene
meshes = [o for o in scene.objects if o.type == "MESH"]
out = {"blender": bpy.app.version_string, "objects": len(scene.objects), "meshes": len(meshes),
       "frame_start": scene.frame_start, "frame_end": scene.frame_end,
       "with_cache_modifier": sum(any(m.type == "MESH_SEQUENCE_CACHE" for m in o.modifiers) for o in meshes),
       "material_slots": {o.name: [s.material.name if s.material else None for s in o.material_slots] for o in meshes},
       "faces": sum(len(o.data.polygons) for o in meshes)}
slot_faces = {}
for o in meshes:
    counts = [0] * len(o.material_slots)
    for p in o.data.polygons:
        if p.material_index < len(counts):
            counts[p.material_index] += 1
    slot_faces[o.name] = counts
out["faces_per_slot"] = slot_faces
out["custom_normals"] = sum(bool(getattr(o.data, "has_custom_normals", False)) for o in meshes)
out["color_attributes"] = sorted({a.name for o in meshes for a in o.data.color_attributes})


def positions(frame):
    scene.frame_set(frame)
    dg = bpy.context.evaluated_depsgraph_get()
    res = []
    for o in meshes:
        e = o.evaluated_get(dg)
        me = e.to_mesh()
        step = max(1, len(me.vertices) // 500)
        res.append([tuple(e.matrix_world @ me.vertices[i].co) for i in range(0, len(me.vertices), step)])
        e.to_mesh_clear()
    return res


a, b = positions(scene.frame_start), positions(scene.frame_end)
moved = []
for pa, pb in zip(a, b):
    moved.append(max((sum((x - y) ** 2 for x, y in zip(p, q)) ** 0.5 for p, q in zip(pa, pb)), default=0.0))
out["max_move_first_to_last"] = {o.name: m for o, m in zip(meshes, moved)}
out["animated"] = sum(m > 1e-6 for m in moved)
print("FRACREF_JSON " + json.dumps(out))
'''


def make_usd(folder: Path) -> Path:
    from fracref.config import Settings
    from fracref.pipeline import refine
    from fracref.sim import simulate
    from fracref.surface import load_surface

    surface = load_surface("builtin:clay")
    anim = simulate(surface, scenario="squash", material="clay", tets=600, duration=1.0, fps=24.0, seed=0)
    settings = Settings()
    settings.strength.preset = "clay"
    settings.refine.vertex_budget = 8_000
    settings.output.usd = str(folder / "clay.usdc")
    refine(anim, surface=surface, settings=settings)
    return folder / "clay.usdc"


def main() -> int:
    bpy_python = os.environ.get("FRACREF_BPY_PYTHON", "")
    if not bpy_python:
        print("skipped: set FRACREF_BPY_PYTHON to a Python with bpy (python -m venv v && v/bin/pip install bpy)")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        usd = Path(sys.argv[1]) if len(sys.argv) > 1 else make_usd(Path(tmp))
        script = Path(tmp) / "check.py"
        script.write_text(BPY_SCRIPT)
        run = subprocess.run([bpy_python, str(script), str(usd)], capture_output=True, text=True, timeout=1800)
        line = next((ln for ln in run.stdout.splitlines() if ln.startswith("FRACREF_JSON ")), None)
        if line is None:
            print(run.stdout[-2000:], run.stderr[-2000:], sep="\n")
            print(f"Blender did not report (exit {run.returncode})")
            return 1
        seen = json.loads(line.split(" ", 1)[1])
        seen["usd"] = str(usd)
    slots_ok = all({"exterior", "fracture"} <= {s for s in slots if s} for slots in seen["material_slots"].values())
    seen["every_fragment_has_both_materials"] = slots_ok
    from common import write_json

    print(json.dumps(seen, indent=1))
    print(write_json("blender_import", seen))
    return 0 if seen["animated"] > 0 and slots_ok else 1


if __name__ == "__main__":
    sys.exit(main())
