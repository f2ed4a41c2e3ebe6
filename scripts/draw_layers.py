"""Draw the package layers and their imports, from the code: docs/figures/layers.png.

One box per subpackage (or top-level module) of solver_lib, stacked by its layer in
tests/test_architecture.py (the contract the import test enforces), and one per part of
framefield_addon, stacked by its own imports. An arrow runs from each box to every box it
imports from (lazy imports included); an arrow that goes up a layer, against the contract, is red.
Prints the edges it drew.

    .venv/bin/python scripts/draw_layers.py [--out docs/figures]
"""

import importlib.util
import textwrap

import _common

ROOT = _common.PROJECT_ROOT
ADDON = ROOT / "framefield_addon"


def _architecture_test():
    """tests/test_architecture.py as a module: the layer table and its import parser."""
    spec = importlib.util.spec_from_file_location("test_architecture", ROOT / "tests" / "test_architecture.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def solver_boxes(arch):
    """{box: (layer, [module names])} and the set of (from box, to box) imports of solver_lib."""
    modules, graph = arch._internal_graph()
    boxes = {}
    for name in sorted(modules):
        box = arch._layer(name)
        boxes.setdefault(box, (arch.LAYERS.get(box, -1), []))[1].append(modules[name].stem)
    edges = {(arch._layer(a), arch._layer(b)) for a, targets in graph.items() for b, _ in targets}
    return boxes, {(a, b) for a, b in edges if a != b}


def _addon_box(module):
    """The box of an add-on module: its subpackage (blender, worker) or the top-level module."""
    parts = module.split(".")[1:]
    return parts[0] if parts and parts[0] in ("blender", "worker") and len(parts) > 1 else (parts or ["__init__"])[0]


def addon_boxes(arch):
    """{box: (rank, [module names])}, add-on -> add-on imports and add-on -> solver_lib imports.

    Ranks come from the imports (a box sits above everything it imports); the vendored
    framefield_addon.solver_lib and the worker's top-level solver_lib both count as solver_lib."""
    modules = {}
    for path in sorted(ADDON.rglob("*.py")):
        relative = path.relative_to(ROOT)
        if "solver_lib" in relative.parts:
            continue
        parts = list(relative.with_suffix("").parts)
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        modules[".".join(parts)] = path
    inner, outer = set(), set()
    for name, path in modules.items():
        for target, _ in arch._imports(name, path):
            if target.startswith("framefield_addon.solver_lib.") or target.startswith("solver_lib."):
                solver = "solver_lib." + target.split("solver_lib.", 1)[1]
                outer.add((_addon_box(name), arch._layer(solver)))
            elif target in modules and _addon_box(target) != _addon_box(name):
                inner.add((_addon_box(name), _addon_box(target)))
    boxes = {}
    for name, path in modules.items():
        boxes.setdefault(_addon_box(name), []).append(path.stem)
    rank = {}

    def depth(box, seen=()):
        if box not in rank:
            below = [b for a, b in inner if a == box and b not in seen]
            rank[box] = 1 + max((depth(b, seen + (box,)) for b in below), default=-1)
        return rank[box]

    for box in boxes:
        depth(box)
    return {b: (rank[b], sorted(set(m))) for b, m in boxes.items()}, inner, outer


def draw(solver, solver_edges, addon, addon_edges, cross_edges, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    layers = sorted({layer for layer, _ in solver.values()})
    row_of = {layer: i for i, layer in enumerate(layers)}
    height = len(layers)
    box_h, gap = 0.62, 0.38
    pos = {}  # (side, box) -> (x centre, y centre, width)
    for layer in layers:
        names = sorted(b for b, (lay, _) in solver.items() if lay == layer)
        if len(names) == 1:  # zigzag, so arrows that skip layers do not all run down one line
            pos[("s", names[0])] = (2.4 + 1.4 * (row_of[layer] % 2), row_of[layer], 4.2)
            continue
        width = 5.6 / len(names) - 0.25
        for i, name in enumerate(names):
            pos[("s", name)] = (0.3 + (i + 0.5) * (5.6 / len(names)), row_of[layer], width)
    ranks = sorted({r for r, _ in addon.values()})
    step = (height - 1) / max(len(ranks) - 1, 1)
    for r in ranks:
        names = sorted(b for b, (rank, _) in addon.items() if rank == r)
        width = 4.5 / len(names) - 0.15
        for i, name in enumerate(names):
            pos[("a", name)] = (6.5 + (i + 0.5) * (4.5 / len(names)), ranks.index(r) * step, width)

    fig, ax = plt.subplots(figsize=(12, 0.78 * height + 1.6))
    ax.set_xlim(0, 11.1)
    ax.set_ylim(-0.7, height - 0.1 + 0.6)
    ax.axis("off")
    ax.text(3.1, height - 0.15, "solver_lib  (layer of tests/test_architecture.py: bottom = lowest)",
            ha="center", fontsize=10, weight="bold")
    ax.text(8.75, height - 0.15, "framefield_addon  (stacked by its imports)", ha="center", fontsize=10,
            weight="bold")
    for (side, name), (x, y, w) in pos.items():
        layer, members = solver[name] if side == "s" else addon[name]
        is_package = (side == "s" and (ROOT / "solver_lib" / name).is_dir()) or (side == "a" and (ADDON / name).is_dir())
        title = f"{name}/" if is_package else f"{name}.py"
        if side == "s":
            title = f"{layer}  {title}"
        colour = "#dbe8f6" if side == "s" else "#f6e7d3"
        ax.add_patch(FancyBboxPatch((x - w / 2, y - box_h / 2), w, box_h, boxstyle="round,pad=0.02,rounding_size=0.08",
                                    fc=colour, ec="#4a5a6a", lw=1.0, zorder=3))
        ax.text(x, y + 0.14, title, ha="center", va="center", fontsize=9, weight="bold", zorder=4)
        if is_package:
            listed = " ".join(m for m in sorted(members) if m != "__init__")
            lines = textwrap.wrap(listed, max(int(w * 19), 12))
            if len(lines) > 2:  # a narrow box: smaller print, so every module is listed
                lines = textwrap.wrap(listed, max(int(w * 24), 12))
            ax.text(x, y - 0.13 - 0.03 * max(len(lines) - 2, 0), "\n".join(lines), ha="center", va="center",
                    fontsize=6.2 if len(lines) <= 2 else 5.0, color="#333333", zorder=4, linespacing=1.0)

    all_edges = ([(("s", a), ("s", b)) for a, b in solver_edges] + [(("a", a), ("a", b)) for a, b in addon_edges]
                 + [(("a", a), ("s", b)) for a, b in cross_edges])

    def ports(box, ends, other):
        """x of each arrow end on ``box``'s edge, spread along it in the order of the far ends' x."""
        ends = sorted(ends, key=lambda e: pos[other(e)][0])
        x, _, w = pos[box]
        return {e: x - w / 2 + w * (k + 1) / (len(ends) + 1) for k, e in enumerate(ends)}

    out_x, in_x = {}, {}
    for box in pos:
        out_x.update(ports(box, [e for e in all_edges if e[0] == box], lambda e: e[1]))
        in_x.update(ports(box, [e for e in all_edges if e[1] == box], lambda e: e[0]))

    def arrow(a, b, colour, alpha, rad):
        (_, ya, _), (_, yb, _) = pos[a], pos[b]
        down = yb < ya
        start = (out_x[(a, b)], ya - box_h / 2 if down else ya + box_h / 2)
        end = (in_x[(a, b)], yb + box_h / 2 if down else yb - box_h / 2)
        ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=9, color=colour, alpha=alpha,
                                     lw=0.9, connectionstyle=f"arc3,rad={rad}", zorder=2, shrinkA=1, shrinkB=1))

    upward = []
    for a, b in sorted(solver_edges):
        up = solver[b][0] >= solver[a][0]
        upward += [(a, b)] if up else []
        arrow(("s", a), ("s", b), "#c0392b" if up else "#34495e", 0.9 if up else 0.5, 0.08)
    for a, b in sorted(addon_edges):
        up = addon[b][0] >= addon[a][0]
        arrow(("a", a), ("a", b), "#c0392b" if up else "#7f5a2a", 0.9 if up else 0.6, 0.08)
    for a, b in sorted(cross_edges):
        arrow(("a", a), ("s", b), "#7f8c8d", 0.35, 0.0)
    ax.text(0.3, -0.62, "arrow: imports from (lazy imports included); red: against the layers",
            fontsize=8, color="#555555")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return upward


def main(argv=None):
    parser = _common.parser(__file__, __doc__)
    _common.add_out(parser, __file__)
    parser.set_defaults(out=ROOT / "docs" / "figures")
    args = _common.parse_args(parser, argv)
    arch = _architecture_test()
    solver, solver_edges = solver_boxes(arch)
    addon, addon_edges, cross_edges = addon_boxes(arch)
    path = args.out / "layers.png"
    upward = draw(solver, solver_edges, addon, addon_edges, cross_edges, path)
    for a, b in sorted(solver_edges):
        print(f"solver_lib.{a} -> solver_lib.{b}" + ("   (against the layers)" if (a, b) in upward else ""))
    for a, b in sorted(addon_edges):
        print(f"framefield_addon.{a} -> framefield_addon.{b}")
    for a, b in sorted(cross_edges):
        print(f"framefield_addon.{a} -> solver_lib.{b}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
