"""Build dist/framefield-<version>.zip, an installable Blender extension.

Zip layout (the extension root): blender_manifest.toml, the framefield_addon package files,
solver_lib/ (a real copy, not the repository's symlink) and wheels/*.whl.

Wheels are downloaded with ``pip download --only-binary=:all: --python-version 3.11
--platform TAG --no-deps`` for the solver's dependencies (never numpy: Blender ships numpy
1.26). Platforms without a wheel for a package are skipped and reported.

    python scripts/build_extension.py [--platform linux-x64 ...] [--no-wheels] [--output-dir dist]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import zipfile

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON_DIR = os.path.join(REPO_ROOT, "framefield_addon")
SOLVER_DIR = os.path.join(REPO_ROOT, "solver_lib")
MANIFEST = os.path.join(REPO_ROOT, "blender_manifest.toml")

# cvxpy 1.7.5 requires osqp, clarabel, scs, numpy, scipy; osqp requires jinja2 (-> markupsafe),
# setuptools and joblib; clarabel requires cffi (-> pycparser).
REQUIREMENTS = [
    "scipy==1.15.3", "cvxpy==1.7.5", "clarabel==0.11.1", "scs==3.2.8", "osqp==1.1.3",
    "jinja2==3.1.6", "markupsafe==3.0.4", "joblib==1.6.0", "setuptools==65.5.0",
    "cffi==2.1.1", "pycparser==3.12", "pytetwild==0.2.3",
]

# Blender platform name -> pip platform tags, tried in order. pip also accepts wheels for older
# manylinux / macOS versions than the tag names, so the newest tag goes first (glibc 2.28 is
# Blender 4.2's minimum; some macOS wheels, e.g. pytetwild's, need macOS 15).
PLATFORMS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_15_0_arm64", "macosx_11_0_arm64"],
    "macos-x64": ["macosx_15_0_x86_64", "macosx_10_9_x86_64"],
}

EXCLUDE_DIRS = {"__pycache__", ".pytest_cache"}


def read_version(manifest_text):
    match = re.search(r'^version\s*=\s*"([^"]+)"', manifest_text, re.MULTILINE)
    if not match:
        raise SystemExit("blender_manifest.toml has no version")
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


def download_wheels(platforms, target):
    """pip-download every requirement for every platform. -> (wheel file names, missing list)."""
    os.makedirs(target, exist_ok=True)
    missing = []
    for platform in platforms:
        for requirement in REQUIREMENTS:
            for tag in PLATFORMS[platform]:
                command = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
                           "--only-binary=:all:", "--python-version", "3.11", "--implementation", "cp",
                           "--platform", tag, "--no-deps", "--dest", target, requirement]
                if subprocess.run(command, capture_output=True, text=True).returncode == 0:
                    break
            else:
                missing.append((platform, requirement))
    wheels = sorted(f for f in os.listdir(target) if f.endswith(".whl"))
    if any(w.startswith("numpy-") for w in wheels):
        raise SystemExit("numpy wheel must not be bundled (Blender ships numpy)")
    return wheels, missing


def _add_tree(archive, source, prefix):
    for root, dirs, files in os.walk(source, followlinks=False):
        dirs[:] = sorted(d for d in dirs if d not in EXCLUDE_DIRS and not
                         (d == "solver_lib" and root == source and prefix == ""))
        for name in sorted(files):
            if name.endswith((".pyc", ".pyo")):
                continue
            path = os.path.join(root, name)
            archive.write(path, os.path.join(prefix, os.path.relpath(path, source)))


def build(platforms, with_wheels, output_dir):
    with open(MANIFEST, encoding="utf-8") as f:
        manifest_text = f.read()
    version = read_version(manifest_text)
    os.makedirs(output_dir, exist_ok=True)
    zip_path = os.path.join(output_dir, f"framefield-{version}.zip")
    with tempfile.TemporaryDirectory(prefix="framefield_build_") as tmp:
        wheels, missing = download_wheels(platforms, os.path.join(tmp, "wheels")) if with_wheels else ([], [])
        with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("blender_manifest.toml", manifest_with(manifest_text, wheels, platforms if with_wheels else []))
            _add_tree(archive, ADDON_DIR, "")  # skips the solver_lib symlink
            _add_tree(archive, os.path.realpath(SOLVER_DIR), "solver_lib")
            for wheel in wheels:
                archive.write(os.path.join(tmp, "wheels", wheel), f"wheels/{wheel}")
    return zip_path, wheels, missing


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="limit wheels to this platform (repeatable; default: all four)")
    parser.add_argument("--no-wheels", action="store_true", help="bundle no wheels (quick build)")
    parser.add_argument("--output-dir", default=os.path.join(REPO_ROOT, "dist"))
    args = parser.parse_args(argv)
    platforms = args.platform or list(PLATFORMS)
    zip_path, wheels, missing = build(platforms, not args.no_wheels, args.output_dir)
    print(f"wrote {zip_path} ({len(wheels)} wheels)")
    for platform, requirement in missing:
        print(f"no wheel for {requirement} on {platform}: skipped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
