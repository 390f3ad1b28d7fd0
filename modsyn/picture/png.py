"""The static picture: the arm at every target's solution with the task's targets and obstacles, an oblique
perspective view and an orthographic plan view side by side, drawn by matplotlib's mplot3d from the scene."""
from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..files import atomic_write
from .mesh import transform
from .scene import mix, pose44, scene


def _summary(sc: dict) -> str:
    return (f"cost {sc['cost']:.3f} ({sc['n_joints']} joint{'s' if sc['n_joints'] != 1 else ''}, "
            f"{sc['mass']:.2f} kg)   \u00b7   {'feasible' if sc['feasible'] else 'NOT feasible'}   \u00b7   "
            f"targets reached {sc['n_reached']}/{sc['n_targets']}"
            + (f"   \u00b7   {' + '.join(sc['evaluators'])}" if sc["evaluators"] else ""))


def _target_line(t: dict) -> str:
    state = "reached" if t["reached"] else f"NOT reached ({t['failure']})"
    pen = f", penetration {1000 * t['penetration']:.1f} mm" if t["penetration"] > 0 else ""
    return (f"{t['label']} {state}, error {1000 * t['position_error']:.1f} mm / {t['angle_error_deg']:.1f}\u00b0"
            + pen)


def _wrap_arrangement(names, width: int) -> list[str]:
    """The arrangement string broken only between modules, each broken line ending in ">" so it reads on."""
    lines, cur = [], ""
    for k, name in enumerate(names):
        piece = name if k == 0 else f" > {name}"
        if cur and len(cur) + len(piece) > width:
            lines.append(cur + " >")
            cur = name
        else:
            cur += piece
    return lines + [cur]


def _rgb(hex_color: str) -> np.ndarray:
    return np.array([int(hex_color[i:i + 2], 16) / 255 for i in (1, 3, 5)])


def padded_polygons(polys) -> np.ma.MaskedArray:
    """Polygons of different vertex counts as one (n, max, 3) masked array, the padding masked and finite.

    Handed a ragged list, mplot3d pads it with np.empty and projects the padding before masking it: whatever the
    uninitialised memory holds goes through the projection, and huge leftovers there are the intermittent
    "overflow encountered in dot" (matplotlib issue 32272). Padding with each polygon's own first vertex is
    harmless whatever mplot3d does with it, and the mask keeps it out of the drawing and the depth sort as before.
    """
    width = max(len(p) for p in polys)
    data = np.empty((len(polys), width, 3))
    mask = np.zeros((len(polys), width, 3), dtype=bool)
    for i, p in enumerate(polys):
        data[i, :len(p)] = p
        data[i, len(p):] = p[0]
        mask[i, len(p):] = True
    return np.ma.MaskedArray(data, mask=mask)


def robot_png(evaluation, task, path, title=None) -> Path:
    """Write a PNG of the arm at every target's solution with the task's targets and obstacles, in an oblique
    perspective view and an orthographic top view side by side. Returns the path."""
    # Figure + the Agg canvas directly, not pyplot: no global backend switch in the caller's process, no screen.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    sc = scene(evaluation, task, title=title)
    path = Path(path)
    light = np.array([-0.35, -0.5, 0.8])
    light /= np.linalg.norm(light)

    # One polygon list for everything solid or translucent, so matplotlib's per-polygon depth sort orders arms,
    # obstacles and the base against each other; per-artist sorting would get overlapping arms wrong.
    polys, fills, edges, widths = [], [], [], []

    def add_mesh(m: dict, pose, color, alpha, lw=0.0):
        T = pose44(pose)
        W = transform(T, np.array(m["vertices"]))
        N = np.array(m["normals"]) @ T[:3, :3].T
        base = _rgb(color)
        for f, nrm in zip(m["faces"], N):
            fill = np.clip(base * (0.45 + 0.55 * abs(float(nrm @ light))), 0, 1)
            polys.append(W[f])
            fills.append((*fill, alpha))
            edges.append((*fill, alpha))
            widths.append(lw)

    obstacle_edges = []
    for o in sc["obstacles"]:
        add_mesh(o, o["pose"], sc["obstacle_color"], 0.16)
        T = pose44(o["pose"])
        obstacle_edges.extend(transform(T, np.array(e)) for e in o["edges"])
    add_mesh(sc["base"], sc["base"]["pose"], sc["base_color"], 1.0, lw=0.3)
    for c, t, colors in zip(sc["configs"], sc["targets"], sc["shape_colors"]):
        for m, pose, col in zip(sc["shapes"], c["shapes"], colors):
            add_mesh(m, pose, col, 1.0 if t["reached"] else 0.3, lw=0.3)
    polys = padded_polygons(polys)

    lo, hi = np.array(sc["bounds"][0]), np.array(sc["bounds"][1])
    mid, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    arrow = 0.14 * half

    fig = Figure(figsize=(15, 8.2), dpi=100)
    FigureCanvasAgg(fig)
    arr_lines = _wrap_arrangement(sc["modules"], 165)
    n_legend = len(sc["targets"]) + (1 if sc["obstacles"] else 0) + 1
    ncol = min(n_legend, 4)
    bottom = 0.05 + 0.03 * math.ceil(n_legend / ncol)
    top = 0.87 - 0.02 * (len(arr_lines) - 1)
    # (title, elevation, azimuth, projection, left, width, zoom): matplotlib pads 3D axes generously, and an
    # orthographic plan view needs more zoom than a perspective one to fill the same space.
    views = [("oblique view", 24, -58, "persp", 0.0, 0.54, 1.02),
             ("top view (looking down -z)", 90, -90, "ortho", 0.54, 0.46, 1.3)]
    for name, elev, azim, proj, left, width, zoom in views:
        ax = fig.add_axes((left, bottom, width, top - bottom), projection="3d", computed_zorder=False)
        ax.set_proj_type(proj, **({"focal_length": 0.6} if proj == "persp" else {}))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1, 1, 1), zoom=zoom)   # equal metres along every axis: reach and clearance read true
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        if proj == "ortho":
            ax.set_zticks([])
        else:
            ax.set_zlabel("z (m)")
        ax.set_title(name, fontsize=11, pad=2)
        for pane in (ax.xaxis.pane, ax.yaxis.pane, ax.zaxis.pane):
            pane.set_facecolor((0.96, 0.96, 0.97, 1.0))
        # Obstacle outlines go under the polygons: whatever stands in front of an edge then covers it, the cheapest
        # hidden-line cue there is.
        if obstacle_edges:
            ax.add_collection3d(Line3DCollection(obstacle_edges, colors=[(0.29, 0.35, 0.44, 0.6)], linewidths=0.7,
                                                 zorder=0.8))
        ax.add_collection3d(Poly3DCollection(polys, facecolors=fills, edgecolors=edges, linewidths=widths,
                                             zorder=1))
        if proj == "persp":
            # Shadows on the floor pane and drop lines from the targets: one perspective view alone does not say
            # how far away a thing is; its footprint on the floor does.
            floor = mid[2] - half
            for c, t in zip(sc["configs"], sc["targets"]):
                S = np.array(c["skeleton"])
                ax.plot(S[:, 0], S[:, 1], np.full(len(S), floor), color=t["color"], alpha=0.3, lw=2.2, zorder=0.5,
                        solid_capstyle="round")
            for t in sc["targets"]:
                p = t["position"]
                ax.plot([p[0], p[0]], [p[1], p[1]], [p[2], floor], color=t["color"], alpha=0.55, lw=0.8,
                        ls=(0, (1, 2)), zorder=0.5)
                ax.scatter(p[0], p[1], floor, s=10, color=t["color"], alpha=0.5, depthshade=False, zorder=0.5)
        # World triad at the base: x red, y green, z blue, the ROS convention; long enough to clear the first
        # actuator, which sits on the origin.
        for axis, col in zip(np.eye(3), ("#d62728", "#2ca02c", "#1f77b4")):
            e = axis * max(0.6 * arrow, 0.12)
            ax.plot([0, e[0]], [0, e[1]], [0, e[2]], color=col, lw=2.0, zorder=3)
        # Lines and markers above the polygons: the skeleton and targets are the facts the viewer checks first.
        for c, t in zip(sc["configs"], sc["targets"]):
            S = np.array(c["skeleton"])
            style = dict(color=mix(t["color"], -0.45), lw=1.3 if t["reached"] else 1.0,
                         ls="-" if t["reached"] else (0, (4, 2.5)), alpha=1.0 if t["reached"] else 0.75, zorder=4)
            ax.plot(S[:, 0], S[:, 1], S[:, 2], **style)
            J = np.array(c["joints"]).reshape(-1, 6)
            if len(J):
                # Each joint's axis as a short stub through its origin, the way kinematic diagrams draw them.
                stubs = np.stack([J[:, :3] - 0.25 * arrow * J[:, 3:], J[:, :3] + 0.5 * arrow * J[:, 3:]], axis=1)
                ax.add_collection3d(Line3DCollection(stubs, colors=[(0.13, 0.13, 0.13, style["alpha"])],
                                                     linewidths=0.9, zorder=4))
                ax.scatter(J[:, 0], J[:, 1], J[:, 2], s=9, color="white", edgecolors=style["color"],
                           linewidths=0.8, depthshade=False, zorder=5, alpha=style["alpha"])
            if not t["reached"]:
                tip, p = np.array(c["tip"])[:3, 3], np.array(t["position"])
                ax.plot(*np.stack([tip, p]).T, color=t["color"], lw=1.0, ls=":", zorder=4)
        for t in sc["targets"]:
            p, nv = np.array(t["position"]), np.array(t["axis"])
            ax.quiver(*p, *(nv * arrow), color=t["color"], lw=1.8, arrow_length_ratio=0.3, zorder=6)
            if t["frame"]:
                # A full pose: its x and y axes too, red and green like the world triad (the tool axis is z).
                for a, col in zip(t["frame"][:2], ("#d62728", "#2ca02c")):
                    e = p + 0.7 * arrow * np.array(a)
                    ax.plot(*np.stack([p, e]).T, color=col, lw=1.6, zorder=6)
            ax.scatter(*p, s=42, color=t["color"], edgecolors="black", linewidths=0.8, depthshade=False, zorder=7,
                       marker="o" if t["reached"] else "X")
            ax.text(*(p + np.array([0.03, 0.03, 0.04]) * half), t["label"], fontsize=9, fontweight="bold",
                    color=mix(t["color"], -0.3), zorder=8)

    fig.suptitle(sc["title"], fontsize=14, fontweight="bold", y=0.985)
    fig.text(0.5, 0.935, "\n".join(arr_lines + [_summary(sc)]), ha="center", va="top", fontsize=10,
             family="monospace")
    handles = [Line2D([], [], color=t["color"], lw=2.2, ls="-" if t["reached"] else "--",
                      marker="o" if t["reached"] else "X", markeredgecolor="black", markersize=7,
                      label=_target_line(t)) for t in sc["targets"]]
    if sc["obstacles"]:
        handles.append(Patch(facecolor=sc["obstacle_color"], edgecolor="#4a5a70", alpha=0.4,
                             label=f"obstacles ({sc['obstacle_summary']})"))
    bx, by, bz = sc["base"]["position"]
    handles.append(Patch(facecolor=sc["base_color"],
                         label="base at origin" if bx == by == bz == 0 else f"base at ({bx:.2f}, {by:.2f}, {bz:.2f})"))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=9, frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, facecolor="white")
    atomic_write(path, buf.getvalue())
    return path
