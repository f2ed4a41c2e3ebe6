"""Layout of the display node group: columns by data flow, no overlaps, no dead nodes."""

import itertools

import bpy
import pytest

from framefield_addon.blender import glyph_nodes, node_layout

#: nodes that start a data flow of their own: field inputs and primitives
SOURCE_TYPES = {"INPUT_ATTRIBUTE", "POSITION", "SPLINE_LENGTH", "MESH_PRIMITIVE_CUBE"}


def _boxes(tree):
    """name -> (left, top, right, bottom) in absolute coordinates (y up)."""
    boxes = {}
    for node in tree.nodes:
        if node.type == 'FRAME':
            continue
        width, height = node_layout.node_size(node)
        x, y = node.location_absolute
        boxes[node.name] = (x, y, x + width, y - height)
    return boxes


def _overlap(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[3] < b[1] and b[3] < a[1]


def _frame_boxes(tree, boxes):
    frames = {}
    for frame in (n for n in tree.nodes if n.type == 'FRAME'):
        children = [boxes[n.name] for n in tree.nodes if n.parent == frame]
        margin = node_layout.FRAME_MARGIN
        frames[frame.label] = (min(b[0] for b in children) - margin, max(b[1] for b in children) + margin,
                               max(b[2] for b in children) + margin, min(b[3] for b in children) - margin)
    return frames


def _reach(start, step):
    seen, todo = {start}, [start]
    while todo:
        for nxt in step(todo.pop()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


@pytest.fixture
def tree(blender):
    return glyph_nodes.display_node_group()


def test_no_two_nodes_or_frames_overlap(tree):
    boxes = _boxes(tree)
    assert len(boxes) > 80
    for (a, box_a), (b, box_b) in itertools.combinations(boxes.items(), 2):
        assert not _overlap(box_a, box_b), (a, b)
    frames = _frame_boxes(tree, boxes)
    assert len(frames) == 3
    for (a, box_a), (b, box_b) in itertools.combinations(frames.items(), 2):
        assert not _overlap(box_a, box_b), (a, b)
    for node in tree.nodes:
        if node.type != 'FRAME' and node.parent is None:
            assert not any(_overlap(boxes[node.name], f) for f in frames.values()), node.name
    # Every frame is labelled, and the frames hold most nodes.
    assert all(n.label for n in tree.nodes if n.type == 'FRAME')
    assert sum(n.parent is not None for n in tree.nodes if n.type != 'FRAME') > 0.9 * (len(boxes) - 3)


def test_links_run_left_to_right(tree):
    boxes = _boxes(tree)
    for link in tree.links:
        assert boxes[link.from_node.name][2] < boxes[link.to_node.name][0], \
            (link.from_node.name, link.to_node.name)
    group_input = next(n for n in tree.nodes if n.type == 'GROUP_INPUT')
    group_output = next(n for n in tree.nodes if n.type == 'GROUP_OUTPUT')
    left = min(b[0] for b in boxes.values())
    right = max(b[2] for b in boxes.values())
    assert boxes[group_input.name][0] == left and boxes[group_output.name][2] == right


def test_every_node_takes_part(tree):
    """Each node feeds the output and is fed by the group input or by a field source."""
    nodes = [n for n in tree.nodes if n.type != 'FRAME']
    succs = {n.name: [l.to_node.name for l in tree.links if l.from_node == n] for n in nodes}
    preds = {n.name: [l.from_node.name for l in tree.links if l.to_node == n] for n in nodes}
    group_input = next(n.name for n in nodes if n.type == 'GROUP_INPUT')
    group_output = next(n.name for n in nodes if n.type == 'GROUP_OUTPUT')
    assert _reach(group_output, preds.__getitem__) == set(succs)
    # In a DAG every node is reached from the nodes without inputs: those must be the group
    # input or field sources, and the sources' data must meet the group input's on the way out.
    starts = [n for n in nodes if not preds[n.name]]
    assert {n.type for n in starts if n.name != group_input} <= SOURCE_TYPES
    fed = _reach(group_input, succs.__getitem__)
    for node in starts:
        assert _reach(node.name, succs.__getitem__) & fed, node.name
    assert len(fed) > 0.6 * len(nodes)


def test_columns_follow_dependency_depth(blender):
    tree = bpy.data.node_groups.new("Layout test", "GeometryNodeTree")
    tree.interface.new_socket("Value", in_out='INPUT', socket_type="NodeSocketFloat")
    tree.interface.new_socket("Value", in_out='OUTPUT', socket_type="NodeSocketFloat")
    gin, gout = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    a, b, c, d = (tree.nodes.new("ShaderNodeMath") for _ in range(4))
    constant = tree.nodes.new("ShaderNodeValue")
    tree.links.new(gin.outputs[0], a.inputs[0])  # gin -> a -> b -> d -> out, and a -> c -> d
    tree.links.new(a.outputs[0], b.inputs[0])
    tree.links.new(a.outputs[0], c.inputs[0])
    tree.links.new(b.outputs[0], d.inputs[0])
    tree.links.new(c.outputs[0], d.inputs[1])
    tree.links.new(constant.outputs[0], c.inputs[1])
    tree.links.new(d.outputs[0], gout.inputs[0])
    nodes = [n for n in tree.nodes if n.type != 'FRAME']
    depth, _, _ = node_layout.columns(nodes, tree.links)
    column = dict(zip((n.name for n in nodes), depth))
    assert [column[n.name] for n in (gin, a, b, c, d, gout)] == [0, 1, 2, 2, 3, 4]
    assert column[constant.name] == 1  # just left of its consumer c
    first = node_layout.arrange(tree)
    assert node_layout.arrange(tree) == first  # deterministic
    assert first[b.name][0] == first[c.name][0] and first[b.name][1] != first[c.name][1]
    tree.links.new(d.outputs[0], a.inputs[1])
    with pytest.raises(ValueError, match="cycle"):
        node_layout.columns(nodes, tree.links)
