"""Compute a frame field without the UI, save the result and optionally render a preview.

Inside Blender:
    blender -b file.blend -P scripts/batch.py -- --object NAME [options] --output out.blend
With the bpy module:
    python scripts/batch.py [--input model.obj|.stl|.ply|.blend] [--object NAME] [options]
                            [--output out.blend] [--render out.png]

Without --input (and without a .blend opened by Blender) a built-in model is used (--model): a
triangular prism, whose octahedral field has one valence-3 singular curve along the prism axis,
a triangular and a pentagonal prism side by side (valence 3 and valence 5), or Suzanne.
Options: --variety, --method, --seed, --tet-size (edge length / bbox diagonal),
--max-iterations, --max-tets, --glyph-size (bar length / local tet spacing), --density,
--slice-axis, --render-engine WORKBENCH|CYCLES, --resolution W H.
Output paths are checked before any work and written atomically. Prints a short summary; on
error prints one line and exits with a non-zero code.

The add-on it drives is the enabled FrameField extension (``bl_ext.<repository>.framefield``) if
Blender has one, else the ``framefield_addon`` package of a checkout on the import path:
    PYTHONPATH=<project root> .venv/bin/python scripts/batch.py ...
    PYTHONPATH=<project root> blender -b --python-use-system-env file.blend -P scripts/batch.py -- ...
(Blender ignores PYTHONPATH without --python-use-system-env.)
"""

import functools
import importlib
import sys

#: the extension id of blender_manifest.toml: enabled extensions are ``bl_ext.<repository>.<id>``
EXTENSION_ID = "framefield"


@functools.cache  # one add-on per run, even after factory settings disable the extension
def import_addon():
    """The add-on package: the enabled FrameField extension, else ``framefield_addon``."""
    import bpy

    for name in bpy.context.preferences.addons.keys():
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == EXTENSION_ID:
            return importlib.import_module(name)
    try:
        return importlib.import_module("framefield_addon")
    except ModuleNotFoundError as exc:
        if exc.name != "framefield_addon":
            raise
        raise ValueError("the FrameField add-on is not importable: enable the FrameField extension, or put the "
                         "project root on PYTHONPATH (in Blender also pass --python-use-system-env)") from None


def addon_module(name):
    """The add-on's submodule ``name`` (e.g. "compute", "solver_lib.core.atomic_files")."""
    return importlib.import_module(f"{import_addon().__name__}.{name}")


def main():
    try:
        addon = import_addon()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)
    return importlib.import_module(f"{addon.__name__}.headless").main()


if __name__ == "__main__":
    main()
