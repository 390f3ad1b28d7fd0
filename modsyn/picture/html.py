"""The interactive picture: one self-contained HTML file, the page (viewer.html), the scene as JSON and the renderer
(viewer.js) inlined into it at write time, so it opens offline and can be mailed as one file."""
from __future__ import annotations

import html
import json
import re
from importlib import resources
from pathlib import Path

from ..files import atomic_write
from .scene import scene

_SLOT = re.compile(r"__(TITLE|SCENE|SCRIPT)__")


def _asset(name: str) -> str:
    return resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def _scene_json(sc: dict) -> str:
    # "<" escaped as \u003c (still valid JSON) so no title or name can close or confuse the <script> element.
    return json.dumps(sc, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def robot_html(evaluation, task, path, paths=None, title=None) -> Path:
    """Write a self-contained interactive 3D view (one HTML file, own JavaScript, works offline). `paths`:
    optional joint-space paths between consecutive targets, each a list of joint vectors, animated by a play
    button. Returns the path."""
    sc = scene(evaluation, task, paths=paths, title=title)
    script = _asset("viewer.js")
    if "</script" in script.lower():
        raise ValueError("viewer.js contains '</script', which would end the inline <script> element early")
    fill = {"TITLE": html.escape(sc["title"]), "SCENE": _scene_json(sc), "SCRIPT": script}
    # One pass over the template: a title or module name that happens to read "__SCRIPT__" stays text.
    page = _SLOT.sub(lambda m: fill[m.group(1)], _asset("viewer.html"))
    path = Path(path)
    atomic_write(path, page)
    return path
