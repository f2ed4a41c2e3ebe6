"""Node locations from the data flow: a column per dependency depth, a horizontal band per frame.

:func:`arrange` places every node of a node tree so that links run left to right: the group
input is alone in the first column and a node sits one column right of its deepest input;
nodes that depend on nothing but the group input (attributes, primitives, products of settings)
then move right to just before their nearest consumer. Each frame gets its own horizontal band,
so frames never overlap; inside a band a node is placed level with the nodes that feed it,
pushed down only as far as needed to clear the node above it.

Blender computes node heights only when it draws them (``dimensions`` is zero in background
mode), so :func:`node_size` estimates them from the visible sockets.
"""

import numpy as np

HEADER = 40.0  # title bar
SOCKET_ROW = 22.0
BUTTONS = 32.0  # a node's own properties (operation, data type) above its sockets
COLUMN_GAP = 70.0
ROW_GAP = 24.0
#: space between the bands of two frames: their margins plus the frame label
BAND_GAP = 110.0
FRAME_MARGIN = 30.0
#: passes that move each node level with its neighbours
LEVEL_PASSES = 1


def node_size(node):
    """(width, estimated height) of a node as drawn in the node editor."""
    rows = sum(1 for s in node.outputs if s.enabled and not s.hide)
    for socket in node.inputs:
        if not socket.enabled or socket.hide:
            continue
        # An unlinked vector input shows one field per component under its name.
        expanded = socket.type == 'VECTOR' and not socket.is_linked and not socket.hide_value
        rows += 4 if expanded else 1
    return float(node.width), HEADER + BUTTONS + SOCKET_ROW * rows


def _graph(nodes, links):
    """Predecessor and successor lists (node index -> indices) of the linked nodes."""
    index = {node.as_pointer(): i for i, node in enumerate(nodes)}
    preds = [set() for _ in nodes]
    succs = [set() for _ in nodes]
    for link in links:
        a, b = index.get(link.from_node.as_pointer()), index.get(link.to_node.as_pointer())
        if a is not None and b is not None and a != b:
            preds[b].add(a)
            succs[a].add(b)
    return [sorted(p) for p in preds], [sorted(s) for s in succs]


def columns(nodes, links):
    """Column of each node, predecessors and successors (lists of node indices).

    A node's column is one past its deepest input, the group input alone in column 0. Nodes fed
    only by the group input and by such nodes (attribute lookups, primitives, products of
    settings) then move right to just before their nearest consumer, so they stand next to the
    node that uses them.
    """
    preds, succs = _graph(nodes, links)
    depth = [None] * len(nodes)

    def visit(i, trail=()):
        if depth[i] is None:
            if i in trail:
                raise ValueError(f"node tree has a cycle through '{nodes[i].name}'")
            if not preds[i]:
                depth[i] = 0 if nodes[i].type == 'GROUP_INPUT' else 1
            else:
                depth[i] = 1 + max(visit(p, trail + (i,)) for p in preds[i])
        return depth[i]

    for i in range(len(nodes)):
        visit(i)
    order = sorted(range(len(nodes)), key=lambda i: depth[i])
    floating = [False] * len(nodes)
    for i in order:
        floating[i] = nodes[i].type != 'GROUP_INPUT' and all(
            floating[p] or nodes[p].type == 'GROUP_INPUT' for p in preds[i])
    for i in reversed(order):
        if floating[i] and succs[i]:
            depth[i] = max(1, min(depth[s] for s in succs[i]) - 1)
    return depth, preds, succs


def _band_keys(nodes, depth):
    """Band of each node: its frame, and one band for unframed nodes in columns frames also use."""
    framed_columns = {depth[i] for i, n in enumerate(nodes) if n.parent is not None}
    keys = []
    for i, node in enumerate(nodes):
        if node.parent is not None:
            keys.append(node.parent.as_pointer())
        else:
            keys.append("shared" if depth[i] in framed_columns else "free")
    return keys


def _place(bands, members, depth, sizes, wanted, top):
    """Tops (y) of the nodes: bands stacked downward from ``top``, columns stacked inside a band.

    wanted(i, band_top, placed) is the top node i would like; nodes of a column are taken in
    that order (ties: creation order) and pushed down to clear the node above.
    """
    y = {}
    for band in bands:
        bottom = top
        by_column = {}
        for i in members[band]:
            by_column.setdefault(depth[i], []).append(i)
        for column in sorted(by_column):
            nodes = sorted(by_column[column], key=lambda i: -wanted(i, top, y))
            limit = top
            for i in nodes:
                y[i] = min(wanted(i, top, y), limit)
                limit = y[i] - sizes[i][1] - ROW_GAP
                bottom = min(bottom, y[i] - sizes[i][1])
        top = bottom - BAND_GAP
    return y


def arrange(tree):
    """Set the location of every node of ``tree``; frames enclose their children.

    Returns dict node name -> (x, y, width, height) of the non-frame nodes, (x, y) the top
    left corner in absolute node-editor coordinates. Deterministic: the same tree gets the same
    layout.
    """
    nodes = [n for n in tree.nodes if n.type != 'FRAME']
    if not nodes:
        return {}
    depth, preds, succs = columns(nodes, tree.links)
    sizes = [node_size(n) for n in nodes]
    widths = np.zeros(max(depth) + 1)
    for i, d in enumerate(depth):
        widths[d] = max(widths[d], sizes[i][0])
    x = np.concatenate([[0.0], np.cumsum(widths + COLUMN_GAP)])

    members = {}
    for i, key in enumerate(_band_keys(nodes, depth)):
        members.setdefault(key, []).append(i)
    bands = [key for key in members if key != "free"]

    # First pass: each column stacked in creation order. Later passes: each node level with the
    # mean of its inputs (a source: of its consumers), as placed so far or else in the pass before.
    y = _place(bands, members, depth, sizes, lambda i, top, placed: top, 0.0)
    for _ in range(LEVEL_PASSES):
        before = y

        def level(i, top, placed):
            # Unframed nodes (the group input) are placed last: they do not pull.
            neighbours = [j for j in preds[i] if j in before] or [j for j in succs[i] if j in before]
            if not neighbours:
                return top
            centres = [placed.get(j, before[j]) - 0.5 * sizes[j][1] for j in neighbours]
            return float(np.mean(centres)) + 0.5 * sizes[i][1]

        y = _place(bands, members, depth, sizes, level, 0.0)
    # Unframed nodes in columns of their own (group input, output): centred on the bands.
    middle = 0.5 * min((y[i] - sizes[i][1] for i in y), default=0.0)
    by_column = {}
    for i in members.get("free", []):
        by_column.setdefault(depth[i], []).append(i)
    for column in by_column.values():
        limit = middle + 0.5 * (sum(sizes[i][1] for i in column) + ROW_GAP * (len(column) - 1))
        for i in column:
            y[i] = limit
            limit -= sizes[i][1] + ROW_GAP

    boxes = {nodes[i].name: (float(x[depth[i]]), float(y[i]), sizes[i][0], sizes[i][1])
             for i in range(len(nodes))}
    _set_locations(tree, nodes, boxes)
    return boxes


def _set_locations(tree, nodes, boxes):
    # Children are stored relative to their frame: place the frames first.
    for frame in (n for n in tree.nodes if n.type == 'FRAME'):
        children = [boxes[n.name] for n in nodes if n.parent == frame]
        if children:
            frame.location = (min(b[0] for b in children) - FRAME_MARGIN,
                              max(b[1] for b in children) + FRAME_MARGIN)
    for node in nodes:
        node.location_absolute = boxes[node.name][:2]
