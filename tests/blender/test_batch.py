"""scripts/batch.py (framefield_addon.headless) with the bpy module: summary, saved .blend, preview PNG, error exit."""

import os
import subprocess
import sys

import bpy
import pytest

from conftest import REPO_ROOT
from solver_lib.core.atomic_files import check_output_path

BATCH = os.path.join(REPO_ROOT, "scripts", "batch.py")

CUBE_OBJ = """v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8
"""


def _run(*args, cwd):
    # batch.py takes the add-on from the import path (see its docstring), as run_demo.sh does
    env = {**os.environ, "PYTHONPATH": REPO_ROOT}
    return subprocess.run([sys.executable, BATCH, *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


def test_batch_default_model_saves_and_renders(tmp_path):
    out_blend, out_png = tmp_path / "out.blend", tmp_path / "out.png"
    proc = _run("--tet-size", "0.15", "--max-iterations", "30", "--output", str(out_blend),
                "--render", str(out_png), "--resolution", "160", "120", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "FrameField 'Prism'" in proc.stdout and "frames" in proc.stdout
    assert out_png.stat().st_size > 1000 and out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "singular curves shown: valence3" in proc.stdout
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left
    bpy.ops.wm.open_mainfile(filepath=str(out_blend))
    prism = bpy.data.objects["Prism"]
    coll = bpy.data.collections["FrameField Prism"]
    assert coll["framefield_source"] == prism
    roles = sorted(o["framefield_role"] for o in coll.objects)
    assert roles.count("field") == 1 and roles.count("tets") == 1
    assert all(o.parent == prism for o in coll.objects)
    assert not [o for o in bpy.data.objects if o.name.startswith("FrameField Preview")]
    # The solver arrays travel inside the .blend.
    assert "framefield_field" in bpy.data.objects["FrameField Prism"]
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
    assert "flat" in proc.stderr.strip().splitlines()[-1]


def test_batch_refuses_bad_arguments(capsys):
    from framefield_addon import headless

    cases = [
        (["--glyph-size", "-1"], "--glyph-size: must be a positive number"),
        (["--density", "5"], "--density: must be in (0, 1]"),
        (["--resolution", "0", "0"], "--resolution: must be between 16 and 16384"),
        (["--seed", "-1"], "--seed: must be an integer in 0.."),
        (["--tet-size", "0.9"], "--tet-size: must be at most 0.5"),
    ]
    for args, message in cases:
        with pytest.raises(SystemExit) as info:
            headless.parse_args(args)
        assert info.value.code == 2
        assert message in capsys.readouterr().err, args
    for path, extension, message in (("/no/such/dir/x.png", ".png", "does not exist"),
                                     ("out.txt", ".blend", "must end in .blend")):
        with pytest.raises(ValueError, match=message):
            check_output_path(path, "--output", extension)


def test_batch_checks_output_paths_before_any_work(tmp_path):
    existing = tmp_path / "keep.blend"
    existing.write_bytes(b"old")
    proc = _run("--output", str(existing), "--render", str(tmp_path / "nodir" / "x.png"), cwd=tmp_path)
    assert proc.returncode == 1 and "does not exist" in proc.stderr.strip().splitlines()[-1]
    assert "FrameField '" not in proc.stdout  # refused before computing
    assert existing.read_bytes() == b"old"
    proc = _run("--density", "5", cwd=tmp_path)
    assert proc.returncode == 2 and "--density: must be in (0, 1]" in proc.stderr


def test_batch_object_messages(tmp_path):
    script = tmp_path / "scene.py"
    script.write_text(
        "import sys, bpy\n"
        f"sys.path.insert(0, {REPO_ROOT!r})\n"
        "from framefield_addon import headless\n"
        "bpy.ops.wm.read_factory_settings(use_empty=True)\n"
        "try:\n    headless.pick_object(bpy, None)\nexcept ValueError as e:\n    print('A', e)\n"
        "bpy.ops.object.empty_add()\n"
        "from framefield_addon.blender.geometry import surface_from_object, InputError\n"
        "try:\n    surface_from_object(bpy.context, bpy.context.active_object)\nexcept InputError as e:\n    print('B', e)\n")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert "A the scene has no mesh object" in proc.stdout, proc.stderr[-1000:]
    assert "B 'Empty' is an empty object, not a mesh" in proc.stdout
