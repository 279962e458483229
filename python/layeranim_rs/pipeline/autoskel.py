"""Automatic skeletons for any closed (or nearly closed) scan (beyond the paper, whose
skeletons are placed by hand; see docs/skeleton.md, "Automatic skeletons").

1. **Curve skeleton**: the Reeb graph of the geodesic (edge) distance from an
   extremity (``_core.reeb_graph``, Rust): level-set rings cut in bands, each ring a
   node at its centroid, so a limb is a chain of nodes on its axis and a fork a node
   with several successors — in any orientation or pose.
2. **Clean-up**: a spanning tree (a hole or a touching pair of limbs makes a cycle,
   cut at its longest edge); spurs shorter than the body's local radius are pruned
   (bumps, not limbs); forks closer together than their radius merge into one.
3. **Joints**: at every fork and every end, and along each chain at ``spacing`` (or
   the spacing that gives ``joints`` joints); the root at the centre of mass (snapped
   to a fork nearby), or at the end a direction names (``"-z"``: the end farthest
   along −z), an end's name, or a point.
4. **Inside**: every joint is tested by the mesh's generalised winding number
   (``_core.winding_numbers``); one outside is pushed inwards along the surface normal
   of its closest point, and any that remain outside are reported with their depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

import layeranim_rs as la

F64 = npt.NDArray[np.float64]


@dataclass
class AutoSkeletonReport:
    """What :func:`auto_skeleton` found and did."""

    band: float
    spacing: float
    forks: int
    ends: int
    chains: int
    root: str
    centre_of_mass: list[float]
    chain_lengths: list[float]
    moved_inside: dict[str, float] = field(default_factory=dict)
    outside: dict[str, float] = field(default_factory=dict)
    pruned: int = 0
    cycles_cut: int = 0

    def summary(self) -> str:
        s = (
            f"{self.forks} fork(s), {self.ends} end(s), {self.chains} chain(s); joints every "
            f"{self.spacing:.3g} (bands {self.band:.3g}); root {self.root}"
        )
        if self.moved_inside:
            s += f"; {len(self.moved_inside)} joint(s) pushed inside"
        if self.outside:
            worst = max(self.outside.values())
            s += f"; WARNING {len(self.outside)} joint(s) outside the mesh (up to {worst:.3g})"
        return s


def centre_of_mass(mesh: Any) -> F64:
    """The centroid of the solid a closed mesh bounds (the surface's area centroid
    when it bounds no volume)."""
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    if abs(vol.sum()) > 1e-12 * max(float(np.ptp(v, axis=0).max()), 1e-30) ** 3:
        return (vol[:, None] * (a + b + c)).sum(0) / (4.0 * vol.sum())
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return (area[:, None] * (a + b + c) / 3.0).sum(0) / max(area.sum(), 1e-300)


def inside(mesh: Any, points: npt.ArrayLike) -> F64:
    """The mesh's generalised winding number at each point (inside when > 0.5)."""
    from layeranim_rs._core import winding_numbers

    return np.asarray(winding_numbers(mesh, np.ascontiguousarray(points, np.float64)))


def median_edge(mesh: Any) -> float:
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.faces, np.int64)
    e = np.linalg.norm(v[f[:, [1, 2, 0]]] - v[f], axis=2).ravel()
    return float(np.median(e)) if len(e) else 0.0


class _Tree:
    """An undirected tree over Reeb nodes, with positions and radii."""

    def __init__(self, pos: F64, rad: F64, edges: list[tuple[int, int]]) -> None:
        self.pos = pos
        self.rad = rad
        self.adj: dict[int, set[int]] = {i: set() for i in range(len(pos))}
        for a, b in edges:
            self.adj[a].add(b)
            self.adj[b].add(a)

    def remove(self, n: int) -> None:
        for m in self.adj.pop(n):
            self.adj[m].discard(n)

    def chains(self) -> list[list[int]]:
        """Paths between key nodes (degree ≠ 2), each from its lower key end."""
        key = {n for n, a in self.adj.items() if len(a) != 2}
        if not key and self.adj:  # a closed loop only: cut it at its least node
            key = {min(self.adj)}
        seen: set[tuple[int, int]] = set()
        out = []
        for k in sorted(key):
            for m in sorted(self.adj[k]):
                if (k, m) in seen:
                    continue
                path = [k, m]
                while path[-1] not in key:
                    nxt = [x for x in sorted(self.adj[path[-1]]) if x != path[-2]]
                    path.append(nxt[0])
                seen.add((path[0], path[1]))
                seen.add((path[-1], path[-2]))
                out.append(path)
        return out

    def length(self, path: list[int]) -> float:
        p = self.pos[path]
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _spanning_tree(pos: F64, edges: F64 | npt.NDArray[Any]) -> tuple[list[tuple[int, int]], int]:
    """Kruskal's minimum spanning forest by centroid distance (ties by node index)."""
    e = np.asarray(edges, np.int64).reshape(-1, 2)
    w = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
    order = np.lexsort((e[:, 1], e[:, 0], w))
    parent = list(range(len(pos)))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    kept, cut = [], 0
    for k in order:
        a, b = int(e[k, 0]), int(e[k, 1])
        ra, rb = find(a), find(b)
        if ra == rb:
            cut += 1
            continue
        parent[max(ra, rb)] = min(ra, rb)
        kept.append((a, b))
    return kept, cut


def _parse_root(root: str | npt.ArrayLike | None) -> tuple[str, Any]:
    if root is None:
        return "centre", None
    if isinstance(root, str):
        r = root.strip().lower()
        if r in ("centre", "center", "com", "mass"):
            return "centre", None
        axes = {"x": 0, "y": 1, "z": 2}
        if len(r) in (1, 2) and r[-1] in axes and (len(r) == 1 or r[0] in "+-"):
            d = np.zeros(3)
            d[axes[r[-1]]] = -1.0 if r[0] == "-" else 1.0
            return "direction", d
        parts = r.split(",")
        if len(parts) == 3:
            try:
                return "point", np.array([float(x) for x in parts])
            except ValueError:
                pass
        return "name", root.strip()
    p = np.asarray(root, np.float64)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise la.InvalidInputError(f"root must be a name, a direction or 3 numbers, got {root!r}")
    return "point", p


def auto_skeleton(
    mesh: Any,
    joints: int | None = None,
    spacing: float | None = None,
    root: str | npt.ArrayLike | None = None,
    band: float | None = None,
) -> tuple[Any, AutoSkeletonReport]:
    """A skeleton for ``mesh`` from its curve skeleton (module docstring).

    ``joints``: the number of joints wanted (the spacing is chosen to give it, as near
    as the forks and ends allow); ``spacing``: the distance between joints along a
    chain (default: a third of the median chain length); ``root``: ``"centre"``
    (default: the centre of mass), a direction ``"+x"``…``"-z"`` (the end farthest that
    way), an end's name (``"end2"``) or a point ``(x, y, z)`` / ``"x,y,z"``; ``band``:
    the Reeb graph's band width (default: 3 median edge lengths, at least 1/150 of the
    diagonal). Returns the :class:`layeranim_rs.Skeleton` (rest rotations identity,
    joints named ``root``, ``forkK``, ``endK``, ``chainK_I``) and a report.
    """
    from layeranim_rs._core import reeb_graph

    if joints is not None and joints < 2:
        raise la.InvalidInputError(f"joints must be at least 2, got {joints}")
    if spacing is not None and not spacing > 0:
        raise la.InvalidInputError(f"spacing must be positive, got {spacing}")
    if mesh.n_faces < 4:
        raise la.InvalidInputError("an automatic skeleton needs a mesh with faces")
    kind, where = _parse_root(root)
    diag = float(mesh.diagonal())
    h = band if band is not None else max(3.0 * median_edge(mesh), diag / 150.0)
    g = reeb_graph(mesh, float(h))
    pos = np.asarray(g["centroids"], np.float64)
    rad = np.asarray(g["radii"], np.float64)
    edges, cut = _spanning_tree(pos, g["edges"])
    tree = _Tree(pos, rad, edges)
    # keep the largest connected part of the tree (by nodes)
    comp: dict[int, int] = {}
    for s in sorted(tree.adj):
        if s in comp:
            continue
        stack = [s]
        comp[s] = s
        while stack:
            n = stack.pop()
            for m in tree.adj[n]:
                if m not in comp:
                    comp[m] = s
                    stack.append(m)
    sizes: dict[int, int] = {}
    for c in comp.values():
        sizes[c] = sizes.get(c, 0) + 1
    big = max(sorted(sizes), key=lambda c: sizes[c])
    for n in [n for n, c in comp.items() if c != big]:
        tree.remove(n)

    # prune spurs: an end chain shorter than the body radius at its fork is a bump
    pruned = 0
    changed = True
    while changed:
        changed = False
        for path in sorted(tree.chains(), key=tree.length):
            a, b = path[0], path[-1]
            leaf_a, leaf_b = len(tree.adj[a]) == 1, len(tree.adj[b]) == 1
            if leaf_a == leaf_b:
                continue  # fork to fork, or the whole tree
            fork = b if leaf_a else a
            if len(tree.adj[fork]) < 3:
                continue
            if tree.length(path) < max(1.5 * tree.rad[fork], 2.0 * h):
                for n in path:
                    if n != fork:
                        tree.remove(n)
                pruned += 1
                changed = True
                break

    # merge forks joined by a chain shorter than their radius into one (at the mean)
    changed = True
    while changed:
        changed = False
        for path in tree.chains():
            a, b = path[0], path[-1]
            if len(tree.adj[a]) < 3 or len(tree.adj[b]) < 3 or a == b:
                continue
            if tree.length(path) < max(tree.rad[a], tree.rad[b], 2.0 * h):
                tree.pos[a] = tree.pos[path].mean(axis=0)
                for n in path[1:]:
                    for m in list(tree.adj[n]):
                        if m not in path:
                            tree.adj[a].add(m)
                            tree.adj[m].add(a)
                    tree.remove(n)
                changed = True
                break

    chains = tree.chains()
    if not chains:
        raise la.InvalidInputError("the mesh's curve skeleton is a single point")
    _place_forks(tree, chains, mesh, h)
    com = centre_of_mass(mesh)
    forks = sorted(n for n, a in tree.adj.items() if len(a) >= 3)
    ends = sorted(n for n, a in tree.adj.items() if len(a) == 1)
    # end names: by angle-free deterministic order (farthest from the centre first)
    ends.sort(key=lambda n: (-float(np.linalg.norm(tree.pos[n] - com)), n))
    end_name = {n: f"end{k}" for k, n in enumerate(ends)}
    fork_name = {n: f"fork{k}" for k, n in enumerate(forks)}

    # the root: a node of the tree (inserting one into a chain where needed)
    def nearest_on_tree(p: F64) -> tuple[int, int, float]:
        best = (chains[0], 0, 0.0, np.inf)
        for path in chains:
            q = tree.pos[path]
            for i in range(len(path) - 1):
                d = q[i + 1] - q[i]
                t = float(np.clip((p - q[i]) @ d / max(float(d @ d), 1e-300), 0.0, 1.0))
                dist = float(np.linalg.norm(q[i] + t * d - p))
                if dist < best[3]:
                    best = (path, i, t, dist)
        path, i, t, _ = best
        return path[i], path[i + 1], t

    if kind == "direction":
        root_node = max(ends, key=lambda n: (float(tree.pos[n] @ where), -n))
        root_label = f"{end_name[root_node]} (farthest along {root!s})"
    elif kind == "name":
        by_name = {v: k for k, v in {**end_name, **fork_name}.items()}
        if where not in by_name:
            known = ", ".join(list(end_name.values()) + list(fork_name.values()))
            raise la.InvalidInputError(f"no end or fork named {where!r}; this mesh has: {known}")
        root_node = by_name[where]
        root_label = str(where)
    else:
        p = com if kind == "centre" else where
        a, b, t = nearest_on_tree(p)
        q = tree.pos[a] + t * (tree.pos[b] - tree.pos[a])
        near = [n for n in forks if np.linalg.norm(tree.pos[n] - q) < 1.5 * max(tree.rad[n], h)]
        if near:
            root_node = min(near, key=lambda n: float(np.linalg.norm(tree.pos[n] - q)))
        elif t < 1e-6 or t > 1 - 1e-6:
            root_node = a if t < 0.5 else b
        else:
            root_node = len(tree.pos)
            tree.pos = np.vstack([tree.pos, q])
            tree.rad = np.append(tree.rad, (1 - t) * tree.rad[a] + t * tree.rad[b])
            tree.adj[a].discard(b)
            tree.adj[b].discard(a)
            tree.adj[root_node] = {a, b}
            tree.adj[a].add(root_node)
            tree.adj[b].add(root_node)
        root_label = "centre of mass" if kind == "centre" else f"nearest {tuple(np.round(p, 4))}"

    # directed chains from the root
    key = {n for n, a in tree.adj.items() if len(a) != 2} | {root_node}
    directed: list[tuple[int, list[int]]] = []  # (parent chain index or -1, path)
    queue: list[tuple[int, int]] = [(root_node, -1)]
    visited = {root_node}
    while queue:
        k, parent_chain = queue.pop(0)
        for m in sorted(tree.adj[k]):
            if m in visited:
                continue
            path = [k, m]
            visited.add(m)
            while path[-1] not in key:
                nxt = [x for x in sorted(tree.adj[path[-1]]) if x not in visited]
                if not nxt:
                    break
                path.append(nxt[0])
                visited.add(nxt[0])
            directed.append((parent_chain, path))
            queue.append((path[-1], len(directed) - 1))
    lengths = [tree.length(p) for _, p in directed]

    def count_for(sp: float) -> int:
        return 1 + sum(max(1, round(L / sp)) for L in lengths)

    if joints is not None:
        lo_s, hi_s = 1e-6 * diag, 2.0 * diag
        for _ in range(60):
            mid = float(np.sqrt(lo_s * hi_s))
            if count_for(mid) > joints:
                lo_s = mid
            else:
                hi_s = mid
        sp = hi_s if abs(count_for(hi_s) - joints) <= abs(count_for(lo_s) - joints) else lo_s
    elif spacing is not None:
        sp = float(spacing)
    else:
        sp = max(float(np.median(lengths)) / 3.0, 2.0 * h)

    node_of = np.asarray(g["node_of"])
    verts = np.asarray(mesh.vertices, np.float64)
    normals = np.asarray(mesh.vertex_normals(), np.float64)
    names = ["root"]
    parents = [-1]
    positions = [tree.pos[root_node].copy()]
    joint_of_node = {root_node: 0}
    for ci, (_pc, path) in enumerate(directed):
        q = tree.pos[path]
        seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        if path[-1] in end_name and arc[-1] > 0:
            # an end joint sits at the centre of the tip's cap: a limb radius inside
            # the extremity (the leaf ring's vertex farthest from the chain), along its
            # normal — not at the last ring's centroid, which lags behind a bent tip
            near = (arc[-1] - arc) <= min(3.0 * h, 0.25 * arc[-1])
            r_end = float(tree.rad[np.asarray(path)[near]].max())
            ring = np.flatnonzero(node_of == path[-1])
            if len(ring) and len(path) >= 2:
                far = ring[np.argmax(np.linalg.norm(verts[ring] - q[-2], axis=1))]
                tip = verts[far]
                e = tip - r_end * normals[far]
                if inside(mesh, e[None, :])[0] > 0.5:
                    keep = np.linalg.norm(q - tip, axis=1) > np.linalg.norm(e - tip) + 1e-12
                    keep[0] = True
                    q = np.vstack([q[: int(np.flatnonzero(keep)[-1]) + 1], e])
                    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
                    arc = np.concatenate([[0.0], np.cumsum(seg)])
        n = max(1, round(arc[-1] / sp))
        prev = joint_of_node[path[0]]
        for i in range(1, n + 1):
            s = arc[-1] * i / n
            j = min(int(np.searchsorted(arc, s, side="right")) - 1, len(seg) - 1)
            t = (s - arc[j]) / seg[j] if seg[j] > 0 else 0.0
            p = q[j] + t * (q[j + 1] - q[j])
            last = i == n
            end = path[-1]
            if last and end in end_name:
                nm = end_name[end]
            elif last and end in fork_name:
                nm = fork_name[end]
            else:
                nm = f"chain{ci}_{i}"
            names.append(nm)
            parents.append(prev)
            positions.append(p)
            prev = len(names) - 1
        joint_of_node[path[-1]] = prev
    pos_j = np.array(positions)

    # every joint inside: push outside ones inwards along the closest point's normal
    rep = AutoSkeletonReport(
        band=float(h),
        spacing=float(sp),
        forks=len(forks),
        ends=len(ends),
        chains=len(directed),
        root=root_label,
        centre_of_mass=[float(x) for x in com],
        chain_lengths=lengths,
        pruned=pruned,
        cycles_cut=int(cut),
    )
    pos_j = push_inside(mesh, pos_j, names, tree, rep)
    off = pos_j.copy()
    for i, p in enumerate(parents):
        if p >= 0:
            off[i] = pos_j[i] - pos_j[p]
    return la.Skeleton(names, parents, off), rep


def _place_forks(tree: _Tree, chains: list[list[int]], mesh: Any, h: float) -> None:
    """Move each fork to where its limbs' axes meet.

    The level sets of a distance from one extremity reach a fork's limbs at different
    distances, so the Reeb node where the rings split sits off the junction's centre
    (by about the body's radius there). Each limb leaving the fork is a line near the
    fork (fitted to its chain's nodes from 1 to 3 radii out); the fork moves to the
    point nearest all those lines (least squares; across the trunk only when two limbs
    form one and a side limb slants along it), when the lines pin it down (no
    direction left free), it stays within two radii, and it is inside the mesh."""
    forks = [n for n, a in tree.adj.items() if len(a) >= 3]
    moved: dict[int, F64] = {}
    for f in forks:
        r = max(float(tree.rad[f]), h)
        a_mat = np.zeros((3, 3))
        b_vec = np.zeros(3)
        lines = 0
        dirs: list[F64] = []
        for path in chains:
            if path[0] == f:
                nodes = path
            elif path[-1] == f:
                nodes = path[::-1]
            else:
                continue
            q = tree.pos[nodes]
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
            sel = q[(arc >= 1.0 * r) & (arc <= 3.0 * r)]
            if len(sel) < 2:
                continue
            m = sel.mean(axis=0)
            d = np.linalg.svd(sel - m)[2][0]
            dirs.append(d if d @ (m - tree.pos[f]) > 0 else -d)
            proj = np.eye(3) - np.outer(d, d)
            a_mat += proj
            b_vec += proj @ m
            lines += 1
        if lines < 2 or np.linalg.eigvalsh(a_mat)[0] < 0.05 * lines:
            continue
        p: F64 = np.asarray(np.linalg.solve(a_mat, b_vec), np.float64)
        # a trunk through the fork (two limbs leaving it in opposite directions) with a
        # side limb slanting along it (arms in an A-pose, legs below a spine): the
        # slanted axes meet beyond the junction, while the rings split where the side
        # limbs leave the trunk, so the Reeb node's place along the trunk is kept and
        # only its offset across the trunk is corrected
        opp = [(i, j) for i in range(len(dirs)) for j in range(i) if dirs[i] @ dirs[j] < -0.9]
        if opp:
            i, j = min(opp, key=lambda ij: float(dirs[ij[0]] @ dirs[ij[1]]))
            t = dirs[i] - dirs[j]
            t /= np.linalg.norm(t)
            side = [abs(float(d @ t)) for k, d in enumerate(dirs) if k not in (i, j)]
            if not side or max(side) > 0.5:
                p = np.asarray(p - t * float((p - tree.pos[f]) @ t), np.float64)
        if np.linalg.norm(p - tree.pos[f]) < 2.0 * r:
            moved[f] = p
    if moved:
        keys = sorted(moved)
        pts = np.array([moved[k] for k in keys])
        ok = inside(mesh, pts) > 0.5
        for k, p, good in zip(keys, pts, ok, strict=True):
            if good:
                tree.pos[k] = p


def push_inside(mesh: Any, pos: F64, names: list[str], tree: _Tree, rep: Any) -> F64:
    """Move joints outside ``mesh`` to just inside it; record what moved and what
    stayed outside (with its distance to the surface) in ``rep``."""
    w = inside(mesh, pos)
    out = np.flatnonzero(w <= 0.5)
    if len(out) == 0:
        return pos
    tri = la.AabbTree(mesh)
    fn = np.asarray(mesh.face_normals(), np.float64)
    pos = pos.copy()
    for i in out:
        p0 = pos[i].copy()
        # local radius: that of the nearest tree node
        k = int(np.argmin(np.linalg.norm(tree.pos - p0, axis=1)))
        depth = max(0.5 * float(tree.rad[k]), 1e-4 * float(mesh.diagonal()))
        for _ in range(4):
            face, cp, _d = tri.closest_points(p0[None, :])
            q = np.asarray(cp)[0] - depth * fn[int(np.asarray(face)[0])]
            if inside(mesh, q[None, :])[0] > 0.5:
                pos[i] = q
                rep.moved_inside[names[i]] = float(np.linalg.norm(q - p0))
                break
            depth *= 0.5
        else:
            _f, _cp, d = tri.closest_points(p0[None, :])
            rep.outside[names[i]] = float(np.asarray(d)[0])
    return pos


def joints_outside(mesh: Any, positions: npt.ArrayLike, names: list[str]) -> dict[str, float]:
    """Joints outside ``mesh`` (winding number ≤ ½) with their distance to it."""
    p = np.ascontiguousarray(positions, np.float64)
    w = inside(mesh, p)
    out = np.flatnonzero(w <= 0.5)
    if len(out) == 0:
        return {}
    _f, _cp, d = la.AabbTree(mesh).closest_points(p[out])
    return {names[i]: float(x) for i, x in zip(out, np.asarray(d), strict=True)}
