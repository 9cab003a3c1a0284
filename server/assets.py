"""The workspace's assets: textures and meshes uploaded through the page.

They live in ``<workspace>/assets/`` (a ``Workspace`` of that sub-folder, so names, atomic
saves and versions follow server/workspace.py) and are named by graphs and scenes by their
workspace path, ``assets/<name>``: the texture folder is the workspace unless ``--textures``
gives another (``Settings.texture_root``). Each kind keeps the limits of its other ways in:

* textures (``.png``, ``.jpg``, ``.jpeg``): at most ``max_image_bytes`` and
  ``max_image_pixels``, and a readable PNG / JPEG header (server/images.py);
* meshes (``.obj``, ``.glb``, ``.gltf``, ``.ply``): at most ``max_mesh_bytes``, parsed by
  the renderer's loader before they are kept (``max_mesh_triangles``, the loader's checks),
  and stored in the mesh store too, so the upload's answer carries the mesh's id.

Uploading bytes equal to the stored file's is a success whatever the precondition (nothing
is written): a page that uploads the same file twice does not need to know it has.
"""

from __future__ import annotations

from .workspace import ASSETS, Workspace

TEXTURES = (".png", ".jpg", ".jpeg")
MESHES = (".obj", ".glb", ".gltf", ".ply")
SUFFIXES = TEXTURES + MESHES


def assets_of(workspace: Workspace) -> Workspace:
    """The assets folder of ``workspace``: made once per service (Service.assets), since a
    Workspace's lock is what makes its check-then-write one step."""
    return Workspace(workspace.top, ASSETS, SUFFIXES)


def kind_of(name: str) -> str:
    """"texture" or "mesh", by the name's extension (already checked by check_name)."""
    return "texture" if name.lower().endswith(TEXTURES) else "mesh"


def limit_of(name: str) -> str:
    """The setting that limits an upload of ``name``'s kind."""
    return "max_image_bytes" if kind_of(name) == "texture" else "max_mesh_bytes"


def workspace_name(name: str) -> str:
    """What a graph or scene calls the asset: its path in the workspace."""
    return f"{ASSETS}/{name}"
