"""Polygon meshes of collision primitives, in the primitive's own frame, with coal's conventions: boxes and cylinders
centred on the origin, cylinders and capsules along z with `length` the straight part.

Both pictures draw these meshes and only these (the HTML view builds none of its own), so the PNG and the browser
show the same solids.
"""
from __future__ import annotations

import math

import numpy as np

# Longest polygon side the painter's sorts see on large faces: both renderers order polygons by their centres, and a
# big face sorted as one polygon paints over whatever stands in front of most of it.
SORT_STEP = 0.1


def _revolution(profile, segments: int):
    """A convex surface of revolution about z from a (radius, z) profile running bottom to top.

    Returns vertices and polygons (vertex index lists). A profile step from or to radius zero at constant z becomes
    one flat cap polygon rather than a fan of slivers: cleaner edges in both renderers.
    """
    ang = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    verts, rings = [], []
    for r, z in profile:
        if r == 0.0:
            rings.append([len(verts)])
            verts.append((0.0, 0.0, z))
        else:
            rings.append(list(range(len(verts), len(verts) + segments)))
            verts.extend((r * c, r * s, z) for c, s in ring)
    faces = []
    for (r0, z0), (r1, z1), a, b in zip(profile, profile[1:], rings, rings[1:]):
        if len(a) == 1 and len(b) == 1:
            continue
        if len(a) == 1 and z0 == z1:
            faces.append(b[::-1])                      # bottom cap
        elif len(b) == 1 and z0 == z1:
            faces.append(a)                            # top cap
        elif len(a) == 1:
            faces.extend([a[0], b[(i + 1) % segments], b[i]] for i in range(segments))
        elif len(b) == 1:
            faces.extend([a[i], a[(i + 1) % segments], b[0]] for i in range(segments))
        else:
            faces.extend([a[i], a[(i + 1) % segments], b[(i + 1) % segments], b[i]] for i in range(segments))
    return np.array(verts), faces


def outward_normals(V: np.ndarray, faces) -> np.ndarray:
    """Unit normals pointing away from the mesh centre (every mesh here is convex and centred on its origin), so
    winding order never matters: the HTML view culls back faces with these."""
    out = []
    for f in faces:
        P = V[f]
        n = np.zeros(3)
        for i in range(len(f)):                         # Newell's method: robust for any planar polygon
            a, b = P[i], P[(i + 1) % len(f)]
            n += np.array([(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]), (a[0] - b[0]) * (a[1] + b[1])])
        n /= np.linalg.norm(n) or 1.0
        if n @ P.mean(axis=0) < 0:
            n = -n
        out.append(n)
    return np.array(out)


def box_mesh(size, step: float = SORT_STEP):
    """A box centred on the origin, each face tiled into cells no longer than `step` (see SORT_STEP)."""
    size = np.asarray(size, dtype=float)
    h = 0.5 * size
    verts, faces = [], []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        nb, nc = (max(1, math.ceil(size[k] / step - 1e-9)) for k in (b, c))
        for sign in (-1.0, 1.0):
            # One grid of corners per face, shared by its cells: the obstacles travel in the HTML.
            first, row = len(verts), nc + 1
            for i in range(nb + 1):
                for j in range(nc + 1):
                    p = np.zeros(3)
                    p[a], p[b], p[c] = sign * h[a], -h[b] + size[b] * i / nb, -h[c] + size[c] * j / nc
                    verts.append(p)
            for i in range(nb):
                for j in range(nc):
                    k = first + i * row + j
                    faces.append([k, k + row, k + row + 1, k + 1])
    return np.array(verts), faces


def shape_edges(kind: str, dims, segments: int = 20) -> np.ndarray:
    """Outline segments (n, 2, 3) that stay put whatever the view: a box's 12 edges, a cylinder's two rims. A sphere
    has none (its outline is the silhouette, which depends on the view)."""
    d = [float(v) for v in dims]
    if kind == "box":
        h = 0.5 * np.asarray(d)
        C = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        return np.array([(C[i], C[j]) for i in range(8) for j in range(i + 1, 8)
                         if np.count_nonzero(C[i] != C[j]) == 1])
    if kind == "cylinder":
        ang = np.linspace(0.0, 2 * math.pi, segments + 1)
        ring = np.stack([d[0] * np.cos(ang), d[0] * np.sin(ang)], axis=1)
        return np.array([[(*ring[i], z), (*ring[i + 1], z)] for z in (-d[1] / 2, d[1] / 2) for i in range(segments)])
    return np.zeros((0, 2, 3))


def shape_mesh(kind: str, dims, segments: int = 20):
    """Vertices and polygons of a primitive (`box` size, `cylinder`/`capsule` radius and length, `sphere` radius)."""
    d = [float(v) for v in dims]
    if kind == "box":
        return box_mesh(d)
    lat = max(4, segments // 4)
    if kind == "cylinder":
        r, h = d[0], d[1] / 2
        rings = max(1, math.ceil(2 * h / SORT_STEP))     # long cylinders get rings, for the same reason as box tiles
        return _revolution([(0.0, -h)] + [(r, z) for z in np.linspace(-h, h, rings + 1)] + [(0.0, h)], segments)
    if kind == "sphere":
        r = d[0]
        th = np.linspace(-math.pi / 2, math.pi / 2, 2 * lat + 1)
        return _revolution([(0.0 if i in (0, 2 * lat) else r * math.cos(a), r * math.sin(a))
                            for i, a in enumerate(th)], segments)
    if kind == "capsule":
        r, h = d[0], d[1] / 2
        th = np.linspace(0.0, math.pi / 2, lat + 1)
        low = [(r * math.sin(a), -h - r * math.cos(a)) for a in th]
        high = [(r * math.cos(a), h + r * math.sin(a)) for a in th]
        prof = [(0.0, low[0][1])] + low[1:] + high[:-1] + [(0.0, high[-1][1])]
        return _revolution(prof, segments)
    raise ValueError(f"no mesh for shape type {kind!r}")


def transform(T: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Points V (n x 3) placed by the homogeneous transform T."""
    return V @ T[:3, :3].T + T[:3, 3]


def translation(xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T
