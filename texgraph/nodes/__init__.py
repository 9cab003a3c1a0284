"""Node declarations; importing this package registers every node type: the built-in ones,
then those of the installed plugins (texgraph.plugins, unless ``TEXGRAPH_PLUGINS=0``).

Every module of this package is imported (in name order), so a new built-in node needs its
own module -- or an existing one -- and nothing else: no list here to edit. Each module
declares its nodes with keyword arguments and full names (``NodeSpec(type=...,
params=(ParamSpec(name=..., kind=..., ...), ...))``); params several modules share are
declared once in ``params`` (and the coordinate transform's in ``transform``).
"""

import importlib
import pkgutil

from texgraph import plugins as _plugins

for _info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    importlib.import_module(f"{__name__}.{_info.name}")

_plugins.load()  # after the built-ins: a plugin's clash with one of them is the plugin's
