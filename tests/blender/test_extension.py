"""The built extension zip installs into Blender, enables and computes a field."""

import importlib.util
import os
import subprocess
import sys
import tomllib
import zipfile

import bpy
import pytest

from conftest import REPO_ROOT


@pytest.fixture
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, os.path.join(REPO_ROOT, "scripts", "build_extension.py"),
                    "--no-wheels", "--output-dir", str(out)], check=True, capture_output=True, text=True)
    (path,) = out.glob("framefield-*.zip")
    return path


def test_zip_layout(built_zip):
    with zipfile.ZipFile(built_zip) as archive:
        names = set(archive.namelist())
        manifest = archive.read("blender_manifest.toml").decode()
    for required in ("blender_manifest.toml", "__init__.py", "worker.py", "solver_lib/__init__.py",
                     "solver_lib/pipeline.py", "solver_lib/rotations.py"):
        assert required in names
    assert not any("__pycache__" in n or n.startswith("tests/") for n in names)
    parsed = tomllib.loads(manifest)
    assert parsed["id"] == "framefield" and parsed["type"] == "add-on"
    assert parsed["license"] == ["SPDX:MIT"] and parsed["blender_version_min"] == "4.2.0"
    assert "wheels" not in parsed  # --no-wheels build
    assert not any(n.startswith("wheels/") for n in names)


def test_manifest_wheels_list_is_written_at_top_level():
    spec = importlib.util.spec_from_file_location(
        "build_extension", os.path.join(REPO_ROOT, "scripts", "build_extension.py"))
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    with open(os.path.join(REPO_ROOT, "blender_manifest.toml"), encoding="utf-8") as f:
        text = f.read()
    wheels = ["scipy-1.15.3-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl"]
    parsed = tomllib.loads(build.manifest_with(text, wheels, ["linux-x64"]))
    assert parsed["wheels"] == ["./wheels/" + wheels[0]]
    assert parsed["platforms"] == ["linux-x64"]
    assert set(parsed["permissions"]) == {"files"}
    assert not any(r.startswith("numpy") for r in build.REQUIREMENTS)


def test_zip_installs_enables_and_runs(built_zip, tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    repos = bpy.context.preferences.extensions.repos
    repo = repos.new(name="FrameField Test", module="ff_test_repo",
                     custom_directory=str(tmp_path / "repo"), source='USER')
    try:
        result = bpy.ops.extensions.package_install_files(
            filepath=str(built_zip), repo="ff_test_repo", enable_on_install=True)
        assert result == {'FINISHED'}
        installed = tmp_path / "repo" / "framefield"
        assert (installed / "solver_lib").is_dir() and not (installed / "solver_lib").is_symlink()
        assert "bl_ext.ff_test_repo.framefield" in bpy.context.preferences.addons
        module = sys.modules["bl_ext.ff_test_repo.framefield"]
        assert module.job.solver_parent_directory() == str(installed)  # its own solver copy

        bpy.ops.mesh.primitive_cube_add()
        props = bpy.context.scene.framefield
        props.edge_length_fac, props.max_iterations = 0.3, 10
        assert bpy.ops.framefield.compute() == {'FINISHED'}
        assert "FrameField Cube" in bpy.data.collections
        assert bpy.data.objects["FrameField Glyphs Cube"].modifiers["FrameField Glyphs"].node_group
        assert bpy.ops.framefield.clear() == {'FINISHED'}

        assert bpy.ops.extensions.package_uninstall(
            repo_index=list(repos).index(repo), pkg_id="framefield") == {'FINISHED'}
        assert not hasattr(bpy.types.Scene, "framefield")
        assert "bl_ext.ff_test_repo.framefield" not in bpy.context.preferences.addons
    finally:
        repos.remove(repo)
