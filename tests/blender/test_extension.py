"""The built extension zip installs into Blender, enables and computes a field."""

import importlib.util
import os
import re
import subprocess
import sys
import tomllib
import zipfile

import bpy
import pytest

from conftest import REPO_ROOT


def _build_module():
    spec = importlib.util.spec_from_file_location(
        "build_extension", os.path.join(REPO_ROOT, "scripts", "build_extension.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, os.path.join(REPO_ROOT, "scripts", "build_extension.py"),
                    "--no-wheels", "--output-dir", str(out)], check=True, capture_output=True, text=True)
    (path,) = out.glob("framefield-*.zip")
    return path


def test_zip_layout_and_validator(built_zip):
    with zipfile.ZipFile(built_zip) as archive:
        names = set(archive.namelist())
        manifest = archive.read("blender_manifest.toml").decode()
    for required in ("blender_manifest.toml", "__init__.py", "worker/worker.py", "solver_lib/__init__.py",
                     "solver_lib/pipeline.py", "solver_lib/core/rotations.py"):
        assert required in names
    assert not any("__pycache__" in n or n.startswith("tests/") for n in names)
    parsed = tomllib.loads(manifest)
    assert parsed["id"] == "framefield" and parsed["type"] == "add-on"
    assert parsed["license"] == ["SPDX:MIT"] and parsed["blender_version_min"] == "4.2.0"
    assert "wheels" not in parsed  # --no-wheels build
    assert not any(n.startswith("wheels/") for n in names)
    # The build already validated it; check again here so a skipped validation cannot pass.
    _build_module().validate(built_zip)


def _fake_wheel(folder, filename):
    """A minimal wheel file (name-version.dist-info/METADATA + WHEEL) with the given file name."""
    name, version = filename.split("-")[:2]
    info = f"{name}-{version}.dist-info"
    with zipfile.ZipFile(folder / filename, "w") as archive:
        archive.writestr(f"{name}/__init__.py", "")
        archive.writestr(f"{info}/METADATA", f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
        archive.writestr(f"{info}/WHEEL", "Wheel-Version: 1.0\nRoot-Is-Purelib: true\nTag: py3-none-any\n")
        archive.writestr(f"{info}/RECORD", "")
    return folder / filename


def test_split_platform_build_validates_with_wheels(tmp_path):
    build = _build_module()
    wheels = tmp_path / "wheels"
    wheels.mkdir()
    pure = _fake_wheel(wheels, "tinypure-1.0-py3-none-any.whl")
    linux = _fake_wheel(wheels, "tinyplat-1.0-cp311-cp311-manylinux_2_28_x86_64.whl")
    win = _fake_wheel(wheels, "tinyplat-1.0-cp311-cp311-win_amd64.whl")
    zips = build.build(["linux-x64", "windows-x64"], str(tmp_path / "out"), [pure, linux, win])
    assert sorted(os.path.basename(z) for z in zips) == ["framefield-0.1.0-linux_x64.zip",
                                                          "framefield-0.1.0-windows_x64.zip"]
    for path, own, other in ((zips[0], linux, win), (zips[1], win, linux)):
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            parsed = tomllib.loads(archive.read("blender_manifest.toml").decode())
        assert f"wheels/{own.name}" in names and f"wheels/{pure.name}" in names
        assert f"wheels/{other.name}" not in names
        # Blender's split build records each package's own wheels and platform in [build.generated].
        generated = parsed["build"]["generated"]
        assert sorted(generated["wheels"]) == sorted(["./wheels/" + own.name, "./wheels/" + pure.name])
        assert generated["platforms"] == [("linux-x64", "windows-x64")[zips.index(path)]]
        build.validate(path)


def test_one_wheel_per_release_and_platform():
    build = _build_module()
    paths = ["/a/linux-x64/pkg-1.0-py3-none-any.whl", "/a/windows-x64/pkg-1.0-py3-none-any.whl",
             "/a/macos-arm64/cv-1.7-cp311-cp311-macosx_10_9_universal2.whl",
             "/a/macos-x64/cv-1.7-cp311-cp311-macosx_10_9_x86_64.whl",
             "/a/linux-x64/cv-1.7-cp311-cp311-manylinux_2_17_x86_64.whl"]
    names = [os.path.basename(p) for p in build.unique_wheels(paths)]
    assert sorted(names) == ["cv-1.7-cp311-cp311-macosx_10_9_universal2.whl",
                             "cv-1.7-cp311-cp311-manylinux_2_17_x86_64.whl", "pkg-1.0-py3-none-any.whl"]


def test_validator_rejects_an_overlong_permission(built_zip, tmp_path):
    build = _build_module()
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(built_zip) as source, zipfile.ZipFile(bad, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "blender_manifest.toml":
                data = re.sub(rb'^files = ".*"$', b'files = "' + b"x" * 80 + b'"', data, flags=re.M)
            target.writestr(item, data)
    with pytest.raises(build.BuildError, match="64"):
        build.validate(bad)


def test_bundled_wheels_come_from_requirements_and_lock():
    build = _build_module()
    pins = build.locked_versions()
    bundled = dict(r.split("==") for r in build.bundled_requirements())
    assert "numpy" not in bundled
    for name in build.requirement_names():
        assert name == "numpy" or bundled[name] == pins[name]
    assert bundled["markupsafe"] == pins["markupsafe"]  # transitive: cvxpy -> osqp -> jinja2 -> markupsafe
    assert all(pins[name] == version for name, version in bundled.items())
    # A CLI-only requirements file is never read: only requirements.txt names are bundled roots.
    assert not {"dask", "pytest", "bpy", "matplotlib"} & set(bundled)
    with pytest.raises(build.BuildError, match="not pinned"):
        build.bundled_requirements(["scipy"], pins={})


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
        assert module.worker.job.solver_parent_directory() == str(installed)  # its own solver copy

        bpy.ops.mesh.primitive_cube_add()
        # Scene settings the user has not set come from the add-on preferences.
        prefs = bpy.context.preferences.addons["bl_ext.ff_test_repo.framefield"].preferences
        prefs.tet_size, prefs.max_iterations, prefs.method = 0.3, 10, "rtr"
        props = bpy.context.scene.framefield
        props.seed = 2
        assert bpy.ops.framefield.compute() == {'FINISHED'}
        assert (props.tet_size, props.max_iterations, props.method, props.seed) == (
            pytest.approx(0.3), 10, "rtr", 2)
        assert "FrameField Cube" in bpy.data.collections
        assert bpy.data.objects["FrameField Cube"].modifiers["FrameField"].node_group
        assert bpy.ops.framefield.clear() == {'FINISHED'}

        assert bpy.ops.extensions.package_uninstall(
            repo_index=list(repos).index(repo), pkg_id="framefield") == {'FINISHED'}
        assert not hasattr(bpy.types.Scene, "framefield")
        assert "bl_ext.ff_test_repo.framefield" not in bpy.context.preferences.addons
    finally:
        repos.remove(repo)
