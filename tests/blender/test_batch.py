"""scripts/batch.py with the bpy module: summary, saved .blend, preview PNG, error exit."""

import os
import subprocess
import sys

import bpy

from conftest import REPO_ROOT

BATCH = os.path.join(REPO_ROOT, "scripts", "batch.py")

CUBE_OBJ = """v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8
"""


def _run(*args, cwd):
    return subprocess.run([sys.executable, BATCH, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_batch_default_model_saves_and_renders(tmp_path):
    out_blend, out_png = tmp_path / "out.blend", tmp_path / "out.png"
    proc = _run("--tet-size", "0.15", "--max-iterations", "30", "--output", str(out_blend),
                "--render", str(out_png), "--resolution", "160", "120", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "FrameField 'Prism'" in proc.stdout and "frames" in proc.stdout
    assert out_png.stat().st_size > 1000 and out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bpy.ops.wm.open_mainfile(filepath=str(out_blend))
    coll = bpy.data.collections["FrameField Prism"]
    roles = sorted(o["framefield_role"] for o in coll.objects)
    assert roles.count("glyphs") == 1 and roles.count("tets") == 1
    assert "FrameField Preview Wire" not in bpy.data.objects
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_batch_obj_input(tmp_path):
    model = tmp_path / "cube.obj"
    model.write_text(CUBE_OBJ)
    proc = _run("--input", str(model), "--tet-size", "0.3", "--max-iterations", "10", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "FrameField 'cube'" in proc.stdout


def test_batch_errors_are_one_line(tmp_path):
    proc = _run("--input", str(tmp_path / "missing.obj"), cwd=tmp_path)
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines()[-1].startswith("error: input file not found")
    plane = tmp_path / "plane.obj"
    plane.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    proc = _run("--input", str(plane), cwd=tmp_path)
    assert proc.returncode == 1
    assert "open surface" in proc.stderr.strip().splitlines()[-1]
