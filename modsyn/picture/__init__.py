"""Pictures of an evaluated robot in its task: a static PNG with two views (png.py) and an interactive offline HTML
view (html.py, viewer.html, viewer.js), both drawing one scene (scene.py) of meshes (mesh.py)."""
from .html import robot_html
from .png import robot_png
from .scene import scene

__all__ = ["robot_html", "robot_png", "scene"]
