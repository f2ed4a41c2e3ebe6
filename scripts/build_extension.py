"""Build dist/framefield-<version>[-<platform>].zip with Blender's own extension builder, then validate.

The package is staged in a temporary directory (blender_manifest.toml, the framefield_addon
files, a real copy of solver_lib/ instead of the repository's symlink, wheels/*.whl) and built
by ``blender_ext.py build`` (what ``blender --command extension build`` runs), with
``--split-platforms`` when wheels are bundled. Every zip written is checked with
``blender_ext.py validate``; a failure stops the build.

Bundled wheels: the distributions named in requirements.txt plus everything they require
(read from the installed packages' metadata), each at the version pinned in
requirements-lock.txt. numpy is never bundled (Blender ships it). Wheels are downloaded with
``pip download --only-binary=:all: --no-deps`` per platform into ``--wheel-dir`` (kept between
builds), or taken from ``--wheels-from DIR`` without downloading.

    python scripts/build_extension.py [--platform linux-x64 ...] [--no-wheels]
                                      [--wheels-from DIR] [--output-dir dist]
"""

import argparse
import importlib.metadata
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON_DIR = os.path.join(REPO_ROOT, "framefield_addon")
SOLVER_DIR = os.path.join(REPO_ROOT, "solver_lib")
MANIFEST = os.path.join(REPO_ROOT, "blender_manifest.toml")
REQUIREMENTS = os.path.join(REPO_ROOT, "requirements.txt")
LOCK = os.path.join(REPO_ROOT, "requirements-lock.txt")

NEVER_BUNDLED = {"numpy"}  # Blender ships numpy 1.26

# Blender platform name -> pip platform tags (pip accepts wheels for these or older versions;
# glibc 2.28 is Blender 4.2's minimum; some macOS wheels, e.g. pytetwild's, need macOS 15).
PLATFORMS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_15_0_arm64", "macosx_11_0_arm64"],
    "macos-x64": ["macosx_15_0_x86_64", "macosx_10_9_x86_64"],
}

EXCLUDE_DIRS = {"__pycache__", ".pytest_cache"}


class BuildError(RuntimeError):
    """The package could not be built or did not validate."""


def canonical(name):
    """PEP 503 normalised distribution name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_lines(path):
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.split("#", 1)[0].strip()
            if line and not line.startswith("-"):
                yield line


def requirement_names(path=REQUIREMENTS):
    """Canonical distribution names listed in a requirements file (versions ignored)."""
    return [canonical(re.split(r"[\s<>=!~;\[]", line, maxsplit=1)[0]) for line in _requirement_lines(path)]


def locked_versions(path=LOCK):
    """dict canonical name -> exact version from a lock file of ``name==version`` lines."""
    pins = {}
    for line in _requirement_lines(path):
        name, sep, version = line.partition("==")
        if not sep:
            raise BuildError(f"{os.path.basename(path)}: {line!r} is not pinned with ==")
        pins[canonical(name.strip())] = version.strip()
    return pins


def _runtime_dependencies(name):
    """Canonical names an installed distribution requires at run time on this Python."""
    from packaging.requirements import Requirement

    try:
        requires = importlib.metadata.distribution(name).requires or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise BuildError(f"{name} is not installed: run scripts/setup_env.sh first") from exc
    out = []
    for text in requires:
        requirement = Requirement(text)
        if requirement.marker is None or requirement.marker.evaluate({"extra": ""}):
            out.append(canonical(requirement.name))
    return out


def bundled_requirements(names=None, pins=None):
    """Sorted ``name==version`` strings of the wheels the extension bundles.

    names: top-level distributions (default: requirements.txt); their run-time dependencies are
    added transitively. pins: name -> version (default: requirements-lock.txt); every bundled
    distribution must be pinned there.
    """
    names = requirement_names() if names is None else [canonical(n) for n in names]
    pins = locked_versions() if pins is None else pins
    seen, todo = set(), list(names)
    while todo:
        name = todo.pop()
        if name in seen or name in NEVER_BUNDLED:
            continue
        seen.add(name)
        todo.extend(_runtime_dependencies(name))
    unpinned = sorted(n for n in seen if n not in pins)
    if unpinned:
        raise BuildError("not pinned in requirements-lock.txt: " + ", ".join(unpinned))
    return [f"{n}=={pins[n]}" for n in sorted(seen)]


def read_version(manifest_text):
    match = re.search(r'^version\s*=\s*"([^"]+)"', manifest_text, re.MULTILINE)
    if not match:
        raise BuildError("blender_manifest.toml has no version")
    return match.group(1)


def manifest_with(manifest_text, wheels, platforms):
    """Manifest text with the final wheels list (and platforms, when wheels are bundled)."""
    listing = "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]" if wheels else ""
    text = re.sub(r"^wheels\s*=\s*\[[^\]]*\]\n?", (listing + "\n") if listing else "", manifest_text,
                  flags=re.MULTILINE)
    if wheels and platforms and not re.search(r"^platforms\s*=", text, re.MULTILINE):
        plat = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]\n"
        text = text.replace("\n[permissions]", "\n" + plat + "\n[permissions]", 1)
    return text


def download_wheels(platforms, requirements, target):
    """pip-download the requirements into target/<platform>. -> (wheel paths, missing list)."""
    missing, paths = [], set()
    base = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
            "--only-binary=:all:", "--python-version", "3.11", "--implementation", "cp", "--no-deps"]
    wanted = {canonical(r.split("==")[0]) + "-" + r.split("==")[1] for r in requirements}
    for platform in platforms:
        folder = os.path.join(target, platform)
        os.makedirs(folder, exist_ok=True)
        command = base + ["--dest", folder] + [a for tag in PLATFORMS[platform] for a in ("--platform", tag)]
        if subprocess.run(command + requirements, capture_output=True, text=True).returncode != 0:
            for requirement in requirements:  # find which ones have no wheel
                if subprocess.run(command + [requirement], capture_output=True, text=True).returncode:
                    missing.append((platform, requirement))
        for name in os.listdir(folder):
            parts = name.split("-")
            if name.endswith(".whl") and canonical(parts[0]) + "-" + parts[1] in wanted:
                paths.add(os.path.join(folder, name))
    return unique_wheels(paths), missing


def unique_wheels(paths):
    """Wheel paths with each file name once and no macOS single-architecture wheel of a release
    that also has a universal2 wheel (both would land in the macos-x64 package)."""
    unique = {}
    for path in sorted(paths):
        unique.setdefault(os.path.basename(path), path)
    universal = {tuple(name.split("-")[:2]) for name in unique if "universal2" in name}
    return sorted(path for name, path in unique.items()
                  if not (tuple(name.split("-")[:2]) in universal and "macosx" in name
                          and "universal2" not in name))


def blender_ext_script():
    """Path of blender_ext.py inside the installed bpy module."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.origin:
        raise BuildError("the bpy module is not installed: run scripts/setup_env.sh first")
    root = os.path.dirname(spec.origin)
    for version in sorted(os.listdir(root), reverse=True):
        path = os.path.join(root, version, "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")
        if os.path.isfile(path):
            return path
    raise BuildError(f"blender_ext.py not found under {root}")


def _run_blender_ext(*args):
    completed = subprocess.run([sys.executable, blender_ext_script(), *args], capture_output=True, text=True)
    output = (completed.stdout + completed.stderr).strip()
    if completed.returncode != 0 or "error" in output.lower():
        raise BuildError(f"blender_ext.py {args[0]} failed: {output}")
    return output


def validate(zip_path):
    """Run Blender's extension validator on zip_path; raises BuildError with its message."""
    return _run_blender_ext("validate", str(zip_path))


def _copy_tree(source, target):
    shutil.copytree(source, target, symlinks=False,
                    ignore=lambda d, names: [n for n in names if n in EXCLUDE_DIRS
                                             or n.endswith((".pyc", ".pyo"))
                                             or os.path.islink(os.path.join(d, n))])


def stage(target, wheel_paths, platforms):
    """Fill target with the package source Blender's builder reads."""
    with open(MANIFEST, encoding="utf-8") as f:
        manifest_text = f.read()
    wheels = sorted(os.path.basename(p) for p in wheel_paths)
    if any(canonical(w.split("-")[0]) in NEVER_BUNDLED for w in wheels):
        raise BuildError("numpy must not be bundled (Blender ships numpy)")
    _copy_tree(ADDON_DIR, target)  # the solver_lib symlink is skipped ...
    _copy_tree(os.path.realpath(SOLVER_DIR), os.path.join(target, "solver_lib"))  # ... and copied
    with open(os.path.join(target, "blender_manifest.toml"), "w", encoding="utf-8") as f:
        f.write(manifest_with(manifest_text, wheels, platforms if wheels else []))
    if wheels:
        os.makedirs(os.path.join(target, "wheels"))
        for path in wheel_paths:
            shutil.copy2(path, os.path.join(target, "wheels", os.path.basename(path)))
    return read_version(manifest_text)


def build(platforms, output_dir, wheel_paths=()):
    """Stage, build with blender_ext.py (split per platform when wheels are given), validate.

    Returns the list of zip paths written to output_dir.
    """
    os.makedirs(output_dir, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="framefield_build_") as tmp:
        source = os.path.join(tmp, "framefield")
        stage(source, list(wheel_paths), platforms)
        out = os.path.join(tmp, "out")
        os.makedirs(out)
        args = ["build", "--source-dir", source, "--output-dir", out]
        _run_blender_ext(*(args + (["--split-platforms"] if wheel_paths else [])))
        zips = []
        for name in sorted(os.listdir(out)):
            if name.endswith(".zip"):
                validate(os.path.join(out, name))
                target = os.path.join(output_dir, name)
                shutil.move(os.path.join(out, name), target)
                zips.append(target)
    if not zips:
        raise BuildError("blender_ext.py build wrote no package")
    return zips


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="bundle wheels for this platform (repeatable; default: all four)")
    parser.add_argument("--no-wheels", action="store_true", help="bundle no wheels (quick build)")
    parser.add_argument("--wheels-from", metavar="DIR", help="bundle the .whl files in DIR (no download)")
    parser.add_argument("--wheel-dir", default=os.path.join(REPO_ROOT, "dist", "wheels"),
                        help="where downloaded wheels are kept between builds")
    parser.add_argument("--output-dir", default=os.path.join(REPO_ROOT, "dist"))
    args = parser.parse_args(argv)
    platforms = args.platform or list(PLATFORMS)
    try:
        missing = []
        if args.no_wheels:
            wheel_paths = []
        elif args.wheels_from:
            wheel_paths = sorted(os.path.join(args.wheels_from, f) for f in os.listdir(args.wheels_from)
                                 if f.endswith(".whl"))
        else:
            wheel_paths, missing = download_wheels(platforms, bundled_requirements(), args.wheel_dir)
        zips = build(platforms, args.output_dir, wheel_paths)
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for path in zips:
        print(f"wrote {path} (validated)")
    for platform, requirement in missing:
        print(f"no wheel for {requirement} on {platform}: skipped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
