"""Extraction at a singular curve where one chart wraps around the curve: copies of a grid point
found on the two sides of the cut have keys (chart, lattice point) related by the cut's transition;
when the map leaves them apart they are still one vertex (:func:`wrapped.wrapped_pairs`), where the
join closes a crack (:func:`wrapped.closing_links`); so are same-key copies left apart."""

import numpy as np

from solver_lib.hexmesh.extract import _corner_vertices, extract_hexes
from solver_lib.hexmesh.quality import HEX_CORNER_OFFSETS, HEX_FACES, boundary_quads, scaled_jacobians
from solver_lib.hexmesh.wrapped import closing_links, wrapped_pairs
from solver_lib.mesh.tetmesh import TetMesh

# Kuhn subdivision of the unit cube into 6 positive tets along the diagonal 0 -> 7
_CUBE = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
_KUHN = np.array([[0, 4, 6, 7], [0, 6, 2, 7], [0, 2, 3, 7], [0, 3, 1, 7], [0, 1, 5, 7], [0, 5, 4, 7]])
QUARTER = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # (x, y) -> (-y, x)


def valence_three_map(n=3, nz=2):
    """A tet mesh around a valence-3 singular curve (the z axis) and its map: the parameter domain is
    the L of three quadrants of [-n, n]^2 x [0, nz] (one chart), closed into a full turn in space
    by scaling the polar angle by 4/3; the ray y = 0 < x is glued to the ray x = 0 > y by the
    quarter turn. Returns mesh, corner_uv (m, 4, 3), face_R, face_t, the number of cells, and
    side_b (m,) bool, the tets of the quadrant x < 0, y < 0."""
    cells = np.array([[i, j, k] for i in range(-n, n) for j in range(-n, n) for k in range(nz)
                      if not (i >= 0 and j < 0)], dtype=float)
    side_b = np.repeat((cells[:, 0] < 0) & (cells[:, 1] < 0), 6)
    # the quadrant x < 0, y < 0 is split mirrored in y (and reordered to stay positive), so that its
    # faces on the cut ray match those across the cut after the quarter turn
    mirrored = (_CUBE * np.array([1, -1, 1]) + np.array([0, 1, 0]))[_KUHN[:, [0, 1, 3, 2]]]
    plain = np.tile(_CUBE[_KUHN], (len(cells), 1, 1))
    split = np.where(side_b[:, None, None], np.tile(mirrored, (len(cells), 1, 1)), plain)
    uv = np.repeat(cells, 6, axis=0)[:, None, :] + split
    # space: the same point for u on the ray x = 0 > y and its image on y = 0 < x
    p = uv.reshape(-1, 3)
    r = np.linalg.norm(p[:, :2], axis=1)
    theta = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * np.pi)
    theta = np.where((r > 0) & np.isclose(p[:, 0], 0) & (p[:, 1] < 0), 1.5 * np.pi, theta)
    phi = theta * 4.0 / 3.0
    world = np.stack([r * np.cos(phi), r * np.sin(phi), p[:, 2]], axis=1) / n
    key = np.round(world, 9)
    uniq, vid = np.unique(key, axis=0, return_inverse=True)
    tets = vid.reshape(-1, 4)
    verts = world[np.unique(vid.reshape(-1), return_index=True)[1]]
    mesh = TetMesh.from_arrays(verts, tets)
    assert mesh.n_flipped == 0 and mesh.n_tets == len(tets)
    ft = mesh.face_tets
    F = len(ft)
    R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
    t = np.zeros((F, 3))
    inner = ft[:, 1] >= 0
    a = np.where(inner, side_b[ft[:, 0]], False)
    b = np.where(inner, side_b[np.maximum(ft[:, 1], 0)], False)
    # the cut: a face between quadrant x < 0, y < 0 and quadrant x >= 0, y >= 0
    q1 = np.all(uv.mean(axis=1)[:, :2] >= 0, axis=1)
    c0 = inner & q1[ft[:, 0]] & b
    c1 = inner & a & q1[np.maximum(ft[:, 1], 0)]
    R[c0] = QUARTER.T  # u_b = Q^T u_a: (r, 0) -> (0, -r)
    R[c1] = QUARTER
    assert c0.sum() + c1.sum() > 0
    return mesh, uv, R, t, len(cells), side_b


def test_the_wrapped_map_gives_exactly_its_cells():
    mesh, uv, R, t, n_cells, _ = valence_three_map()
    ext = extract_hexes(mesh, uv, R, t, hex_size=1.0 / 3.0)
    assert ext.hexes.shape == (n_cells, 8) and ext.skipped == {} and ext.non_manifold_faces == 0
    # the L's lattice points, the glued ray counted once: (2n+1)^2 - n^2 - n per layer
    assert len(ext.vertices) == (49 - 9 - 3) * 3


def test_copies_left_apart_across_the_cut_are_one_vertex():
    mesh, uv, R, t, n_cells, side_b = valence_three_map()
    # the quadrant x < 0, y < 0 shifted by 0.3 cells in its chart: its copies of the grid points on
    # the cut ray lie 0.3 h from the copies found across the cut, under other lattice points
    shifted = uv.copy()
    shifted[side_b] += np.array([0.0, 0.3, 0.0])
    h = 1.0 / 3.0
    ext = extract_hexes(mesh, shifted, R, t, hex_size=h)
    assert ext.hexes.shape == (n_cells, 8) and ext.skipped == {} and ext.non_manifold_faces == 0
    assert len(ext.vertices) == (49 - 9 - 3) * 3
    # without the rule the cut ray's two inner points per layer stay doubled (the outer one lies
    # beyond the surface, joined as an extrapolated corner): a crack of boundary quads in the domain
    old = extract_hexes(mesh, shifted, R, t, hex_size=h, wrapped_merge=0.0)
    assert old.hexes.shape == (n_cells, 8)
    assert len(old.vertices) == len(ext.vertices) + 2 * 3


def _reference_wrapped(mesh, chart, R, t, points, keys, tol, reach):
    ft = mesh.face_tets
    cut = [f for f in range(len(ft)) if ft[f, 1] >= 0 and not (np.allclose(R[f], np.eye(3)) and np.allclose(t[f], 0))]
    cen = mesh.vertices[mesh.faces].mean(axis=1)
    out = {}  # (corner, image key) -> distance to the nearest corner holding that key
    for i in range(len(points)):
        for f in cut:
            if np.linalg.norm(cen[f] - points[i]) > reach:
                continue
            imgs = []
            if keys[i, 0] == chart[ft[f, 0]]:
                imgs.append([chart[ft[f, 1]], *(R[f] @ keys[i, 1:] + t[f])])
            if keys[i, 0] == chart[ft[f, 1]]:
                imgs.append([chart[ft[f, 0]], *(R[f].T @ (keys[i, 1:] - t[f]))])
            for img in imgs:
                if np.allclose(img, keys[i]):
                    continue
                held = [j for j in range(len(points)) if np.allclose(keys[j], img)]
                d = [np.linalg.norm(points[j] - points[i]) for j in held]
                if held and min(d) <= tol:
                    out[(i, tuple(img))] = min(d)
    return out


def test_wrapped_pairs_agree_with_brute_force():
    mesh, uv, R, t, _, _ = valence_three_map(n=2, nz=1)
    rng = np.random.default_rng(5)
    k = 150
    points = rng.uniform(-1, 1, size=(k, 3)) * np.array([1, 1, 0.5]) + np.array([0, 0, 0.5])
    keys = np.concatenate([np.zeros((k, 1)), rng.integers(-2, 3, size=(k, 2)), rng.integers(0, 2, size=(k, 1))],
                          axis=1).astype(float)
    chart = np.zeros(mesh.n_tets, dtype=np.int64)
    for tol, reach in ((0.5, 0.5), (1.0, 1.0), (2.0, 0.7)):
        fast = wrapped_pairs(mesh, chart, R, t, points, keys, tol=tol, face_reach=reach)
        ref = _reference_wrapped(mesh, chart, R, t, points, keys, tol, reach)
        assert len(ref) > 0
        got = {(int(i), tuple(keys[j])): float(np.linalg.norm(points[i] - points[j])) for i, j in fast}
        assert got.keys() == ref.keys()
        assert np.allclose([got[x] for x in ref], [ref[x] for x in ref])


def test_a_loose_tolerance_joins_no_distinct_grid_points():
    # a chart wrapping around the curve holds the image key of a lattice point also at another grid
    # point a cell or two away; with tolerances of several h the key test alone joined those (fewer
    # vertices, inverted cells); only links that close a crack are kept
    mesh, uv, R, t, n_cells, side_b = valence_three_map()
    h = 1.0 / 3.0
    for shift in (0.0, 0.3):
        shifted = uv.copy()
        shifted[side_b] += np.array([0.0, shift, 0.0])
        for reach in (3.0, 6.0):
            ext = extract_hexes(mesh, shifted, R, t, hex_size=h, wrapped_merge=reach, wrapped_face_reach=reach)
            assert ext.hexes.shape == (n_cells, 8) and ext.non_manifold_faces == 0
            assert len(ext.vertices) == (49 - 9 - 3) * 3
            assert np.all(scaled_jacobians(ext.vertices, ext.hexes) > 0)


def _crack_block(nx=4, ny=3, nz=2, crack=2):
    """Cells of an nx x ny x nz grid whose vertices on the plane x = crack are doubled (side b: the
    cells with i >= crack). Returns labels (8c,) of the corners, cell_corners (c, 8), for each
    doubled grid point its two vertex ids (a, b), and its (j, k)."""
    ids = {}

    def vid(p, side):
        key = (p, side if p[0] == crack else 0)
        return ids.setdefault(key, len(ids))

    labels = []
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                side = 1 if i >= crack else 0
                for o in HEX_CORNER_OFFSETS.astype(int):
                    labels.append(vid((i + o[0], j + o[1], k + o[2]), side))
    labels = np.array(labels)
    doubled = [p for (p, s) in ids if s == 1]
    pairs = np.array([(ids[(p, 0)], ids[(p, 1)]) for p in doubled])
    return labels, np.arange(len(labels)).reshape(-1, 8), pairs, np.array([p[1:] for p in doubled])


def _reference_closing(links, labels, cell_corners):
    hexes = labels[cell_corners]
    faces = {}
    for h in hexes:
        for f in HEX_FACES:
            faces.setdefault(frozenset(h[f]), []).append(tuple(h[f]))
    bq = [q[0] for q in faces.values() if len(q) == 1]
    keep = [labels[a] != labels[b] for a, b in links]
    while True:
        parent = list(range(int(labels.max()) + 1))

        def root(v):
            while parent[v] != v:
                v = parent[v]
            return v

        for (a, b), k in zip(links, keep):
            if k:
                parent[root(labels[a])] = root(labels[b])

        def cyc(q):  # the joined quad from its smallest vertex, in its own turning order
            j = [root(v) for v in q]
            s = j.index(min(j))
            return tuple(j[s:] + j[:s])

        new = []
        for (a, b), k in zip(links, keep):
            ok = False
            if k:
                va, vb = labels[a], labels[b]
                for qa in bq:
                    if va not in qa:
                        continue
                    ca = cyc(qa)
                    if len(set(ca)) < 4:
                        continue
                    for qb in bq:
                        if qb is qa or (set(qa) == set(qb)):
                            continue
                        cb = cyc(qb)
                        if cb[0] == ca[0] and cb[1] == ca[3] and cb[3] == ca[1] and cb[2] == ca[2]:
                            # a and b on one closing group: b on qb, or on another quad of the group
                            group = [q for q in bq if set(cyc(q)) == set(ca)]
                            if any(vb in q for q in group):
                                ok = True
                                break
                    if ok:
                        break
            new.append(ok)
        if new == keep:
            return np.array(keep, dtype=bool)
        keep = new


def test_closing_links_keep_the_crack_and_agree_with_brute_force():
    labels, cell_corners, pairs, jk = _crack_block()
    corner_of = {int(v): i for i, v in enumerate(labels)}  # one corner per vertex
    crack = np.array([(corner_of[a], corner_of[b]) for a, b in pairs])
    assert np.all(closing_links(crack, labels, cell_corners))
    # the crack's links close every one of its quads: the cells then share them
    joined = labels.copy()
    for a, b in pairs:
        joined[joined == b] = a
    full = boundary_quads(joined[cell_corners])[0]
    assert len(full) == len(boundary_quads(labels[cell_corners])[0]) - 2 * 3 * 2
    # links between whole interior grid points, and between neighbours on the crack, are dropped;
    # random links are judged as the reference judges them
    rng = np.random.default_rng(3)
    wrong = rng.integers(0, len(labels), size=(12, 2))
    links = np.concatenate([crack, wrong])
    fast = closing_links(links, labels, cell_corners)
    assert fast.tolist() == _reference_closing(links, labels, cell_corners).tolist()
    assert fast[:len(crack)].all() and not fast[len(crack):].any()
    neighbour = np.array([[corner_of[pairs[0, 0]], corner_of[pairs[1, 1]]]])
    alone = closing_links(neighbour, labels, cell_corners)
    assert not alone.any()
    # part of the crack: a quad closes only where all four of its points are linked
    patch = np.all(jk <= 1, axis=1)
    corner = np.all(jk == [3, 2], axis=1)
    part = np.concatenate([crack[patch], crack[corner]])
    assert closing_links(part, labels, cell_corners).tolist() == [True] * int(patch.sum()) + [False]
    for seed in range(6):
        rng = np.random.default_rng(seed)
        pick = rng.random(len(crack)) < 0.7
        links = np.concatenate([crack[pick], rng.integers(0, len(labels), size=(6, 2))])
        assert closing_links(links, labels, cell_corners).tolist() == \
            _reference_closing(links, labels, cell_corners).tolist()


def _grid_corners(cells_ijk, shift_of):
    """Corners (8c, 3) of unit cells at integer positions (c, 3), each corner moved by shift_of(cell,
    lattice point); keys (8c, 4) chart 0 and the lattice point; cells (8c,) and cell_corners (c, 8)."""
    lattice = (cells_ijk[:, None, :] + HEX_CORNER_OFFSETS[None]).reshape(-1, 3)
    cell = np.repeat(np.arange(len(cells_ijk)), 8)
    points = lattice + shift_of(cells_ijk[cell], lattice)
    keys = np.concatenate([np.zeros((len(lattice), 1)), lattice], axis=1)
    return points, keys, cell, cell.reshape(-1, 8) * 8 + np.arange(8)


def test_same_key_copies_apart_across_a_crack_are_one_vertex_only_where_that_closes_it():
    # the cells with i >= 2 find the grid points on the plane x = 2 1.5 h off in y (a map folded
    # there): a crack of boundary quads in the domain
    ijk = np.array([[i, j, k] for i in range(4) for j in range(2) for k in range(2)], dtype=float)
    shift = lambda c, q: np.where(((c[:, 0] >= 2) & (q[:, 0] == 2))[:, None], [0.0, 1.5, 0.0], 0.0)  # noqa: E731
    points, keys, cells, cc = _grid_corners(ijk, shift)
    outside = np.zeros(len(points), dtype=bool)
    kw = dict(tol=1e-9, outside_tol=0.35, same_point_tol=1.0, cell_corners=cc)
    lab = _corner_vertices(points, outside, keys, cells, crack_tol=3.0, **kw)
    assert len(np.unique(lab)) == 5 * 3 * 3
    assert len(np.unique(_corner_vertices(points, outside, keys, cells, crack_tol=0.0, **kw))) == 5 * 3 * 3 + 9
    # two blocks holding the same lattice points 1.5 h apart (a chart overlapping itself): their
    # same-key copies meet no crack (the quads they would make one face the same way), kept apart
    block = ijk[ijk[:, 0] < 2]
    p1, k1, c1, cc1 = _grid_corners(block, lambda c, q: 0.0 * q)
    p2 = p1 + np.array([0.0, 0.0, 1.5])
    points = np.concatenate([p1, p2])
    keys = np.concatenate([k1, k1])
    cells = np.concatenate([c1, c1 + len(block)])
    cc = np.concatenate([cc1, cc1 + len(p1)])
    lab = _corner_vertices(points, np.zeros(len(points), dtype=bool), keys, cells, crack_tol=3.0,
                           tol=1e-9, outside_tol=0.35, same_point_tol=1.0, cell_corners=cc)
    assert len(np.unique(lab)) == 2 * 3 * 3 * 3
