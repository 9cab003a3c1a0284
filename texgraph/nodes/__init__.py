"""Node declarations; importing this package registers every node type: the built-in ones,
then those of the installed plugins (texgraph.plugins, unless ``TEXGRAPH_PLUGINS=0``).

Each module declares its nodes with keyword arguments and full names (``NodeSpec(type=...,
params=(ParamSpec(name=..., kind=..., ...), ...))``); params several modules share are
declared once in ``params`` (and the coordinate transform's in ``transform``).
"""

from .. import plugins as _plugins
from . import (  # noqa: F401
    blend_nodes,
    image_nodes,
    noise_nodes,
    pattern_nodes,
    utility,
    warp,
)

_plugins.load()  # after the built-ins: a plugin's clash with one of them is the plugin's
