"""Node declarations; importing this package registers every node type.

Each module declares its nodes with keyword arguments and full names (``NodeSpec(type=...,
params=(ParamSpec(name=..., kind=..., ...), ...))``); params several modules share are
declared once in ``params`` (and the coordinate transform's in ``transform``).
"""

from texgraph.nodes import (  # noqa: F401
    blend_nodes,
    image_nodes,
    noise_nodes,
    pattern_nodes,
    utility,
    warp,
)
