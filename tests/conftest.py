"""Shared by the tests: the repo on sys.path, two kernel threads, a texture-folder fixture and
``node_params`` (importable: ``from conftest import node_params``)."""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("TEXGRAPH_THREADS", "2")


@pytest.fixture(scope="module")
def textures(tmp_path_factory):
    """A texture folder holding ok.png (4 x 4 red) and escape.png, a link to secret.png next
    to the folder, so that path traversal is checked against a real folder."""
    from PIL import Image

    tmp = tmp_path_factory.mktemp("textures")
    folder = tmp / "textures"
    folder.mkdir()
    Image.new("RGB", (4, 4), (200, 10, 10)).save(folder / "ok.png")
    Image.new("RGB", (2, 2)).save(tmp / "secret.png")
    (folder / "escape.png").symlink_to(tmp / "secret.png")
    return folder


def node_params(node, check=False, **over):
    """Node type ``node``'s param defaults updated with ``over``; ``check``: each passed
    through texgraph.core.values.check_param, as a graph's params are."""
    from texgraph.core.spec import REGISTRY
    from texgraph.core.values import check_param

    spec = REGISTRY[node]
    out = {p.name: p.default for p in spec.params}
    out.update(over)
    if check:
        return {name: check_param(spec.param(name), v) for name, v in out.items()}
    return out

# The base URL of in-process test clients: a Host the service accepts (server/access.py
# refuses others, e.g. TestClient's default "testserver", as DNS rebinding).
LOOPBACK = "http://127.0.0.1"
