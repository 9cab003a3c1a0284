"""Node types from outside the package: plugins in the entry-point group ``texgraph.nodes``.

A plugin is an installed distribution whose metadata declares entry points in the group
``GROUP`` (``[project.entry-points."texgraph.nodes"]`` in its pyproject.toml), each naming a
module that registers its node types on import with ``texgraph.register_node``. Conventions:

* ``load()`` imports every such module once per process, sorted by entry point name (then
  value), after the built-in node modules: ``texgraph.nodes`` calls it when it is first
  imported, which every use of the registry goes through (graph validation, the schema,
  ``/api/nodes``, the CLI, the docs generator, the warm-up). Calling it again imports only
  entry points that were not seen before (a distribution installed meanwhile); what was
  built from the registry before (the JSON Schema, ``/api/nodes``) is not rebuilt.
* A plugin module is imported while texgraph itself is still being imported: at import time
  it may use the declaration API (``texgraph.NodeSpec``, ``InputSpec``, ``OutputSpec``,
  ``ParamSpec``, ``register_node``, ``texgraph.core.spec``, ``texgraph.nodes.params``,
  ``texgraph.kernels``), not ``texgraph.load`` / ``bake`` / ``render`` (call those inside
  functions).
* A plugin loads whole or not at all. One whose import raises (an ImportError, a clash: a
  type name already registered, a malformed declaration refused by ``NodeSpec`` /
  ``ParamSpec`` / ``register_node``, anything else) is recorded as a failure (entry point
  name, module, distribution, ``ExceptionType: message``), logged as a warning on the
  logger ``texgraph.plugins``, and the node types it registered before the error are
  removed again. Nothing else is affected: the built-ins and the other plugins load.
* ``TEXGRAPH_PLUGINS=0`` (or ``false``, ``no``, ``off``) disables loading, for reproducible
  runs; any other value, or none, enables it.
* ``withdraw(name, error)``: a consumer that finds a loaded plugin's declarations unusable
  (the service: a param ``limit`` that is no service setting) removes the plugin's node
  types and records the failure, so the service starts without them.
* ``origin(type)``: the entry point name of the plugin that registered a node type, or
  None for a built-in (the docs generator keeps docs/nodes.md to the built-ins with it).
* ``report()``: the JSON form (``/api/health``, ``texgraph nodes --json``); ``lines()``:
  one human line per plugin (``texgraph --version``, ``texgraph nodes``, ``texgraph serve``).
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from texgraph.core.spec import REGISTRY, NodeSpec, register

GROUP = "texgraph.nodes"
ENV = "TEXGRAPH_PLUGINS"
_OFF = ("0", "false", "no", "off")

log = logging.getLogger("texgraph.plugins")


@dataclass(frozen=True)
class Plugin:
    """One entry point of the group: ``name`` and ``module`` (the entry point's name and
    value), ``distribution`` ("name version" of the distribution declaring it, "" when
    unknown) and ``error`` ("" once loaded; else why it failed or was withdrawn)."""

    name: str
    module: str
    distribution: str = ""
    error: str = ""

    @property
    def ok(self) -> bool:
        return not self.error

    @property
    def nodes(self) -> list[str]:
        """The node types it registered that are in the registry, in registration order."""
        return [t for t in REGISTRY if origin(t) == self.name] if self.ok else []

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "module": self.module,
                             "distribution": self.distribution}
        return d | ({"nodes": self.nodes} if self.ok else {"error": self.error})

    def __str__(self) -> str:
        where = f"module {self.module}" + (f", {self.distribution}" if self.distribution
                                           else "")
        if not self.ok:
            return f"plugin {self.name!r} ({where}) failed: {self.error}"
        return f"plugin {self.name!r} ({where}): " + (", ".join(self.nodes) or "no node types")


_lock = threading.RLock()
_records: dict[tuple[str, str], Plugin] = {}  # (entry point name, value) -> its record
_origins: dict[str, str] = {}  # node type -> entry point name of the plugin registering it
_modules: dict[str, str] = {}  # module imported before its entry point -> entry point name


def enabled() -> bool:
    """False when ``TEXGRAPH_PLUGINS`` is 0 / false / no / off (read at each call)."""
    return os.environ.get(ENV, "").strip().lower() not in _OFF


def load() -> list[Plugin]:
    """Import the group's entry points not seen before (see the module doc); returns their
    records. Never raises for a plugin's fault."""
    if not enabled():
        return []
    with _lock:
        try:
            found = sorted(metadata.entry_points(group=GROUP), key=lambda e: (e.name, e.value))
        except Exception as e:  # unreadable installed metadata: report it, load nothing
            record = _failed(Plugin("(entry points)", GROUP, error=_text(e)))
            _records[record.name, record.module] = record
            return [record]
        new = []
        for ep in found:
            if (ep.name, ep.value) not in _records:
                _records[ep.name, ep.value] = record = _load_one(ep)
                new.append(record)
        return new


def _load_one(ep: metadata.EntryPoint) -> Plugin:
    dist = getattr(ep, "dist", None)
    record = Plugin(ep.name, ep.value, f"{dist.name} {dist.version}" if dist else "")
    before = set(REGISTRY)
    module = ep.value.partition(":")[0]
    # A module already being imported (its own ``import texgraph`` got us here) registers its
    # node types after we return: they are attributed by their adapter's module instead.
    if module in sys.modules:
        _modules.setdefault(module, ep.name)
    try:
        ep.load()
    except (Exception, SystemExit) as e:  # the plugin's fault: report it, undo its half
        for t in set(REGISTRY) - before:
            del REGISTRY[t]
        _modules.pop(module, None)
        return _failed(Plugin(record.name, record.module, record.distribution, _text(e)))
    for t in REGISTRY:
        if t not in before:
            _origins[t] = ep.name
    return record


def _text(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def _failed(record: Plugin) -> Plugin:
    log.warning("%s", record)
    return record


def origin(node_type: str) -> str | None:
    """The entry point name of the plugin that registered ``node_type``; None: built in
    (or not registered)."""
    name = _origins.get(node_type)
    if name is None and _modules and node_type in REGISTRY:
        fn_module = getattr(REGISTRY[node_type].fn, "__module__", None) or ""
        name = next((n for m, n in _modules.items()
                     if fn_module == m or fn_module.startswith(m + ".")), None)
    return name


def plugins() -> list[Plugin]:
    """Every entry point attempted, loaded or failed, in load order."""
    with _lock:
        return list(_records.values())


def loaded() -> list[Plugin]:
    return [p for p in plugins() if p.ok]


def failures() -> list[Plugin]:
    """The plugins that failed to load or were withdrawn, each with its error."""
    return [p for p in plugins() if not p.ok]


def withdraw(name: str, error: str) -> list[str]:
    """Remove the node types of the loaded plugin(s) with entry point name ``name`` from the
    registry and record ``error`` as their failure (logged); returns the types removed."""
    with _lock:
        removed = [t for t in REGISTRY if origin(t) == name]
        for t in removed:
            del REGISTRY[t]
            _origins.pop(t, None)
        for key, record in _records.items():
            if record.name == name and record.ok:
                _records[key] = _failed(Plugin(record.name, record.module,
                                               record.distribution, error))
        return removed


def register_node(spec: NodeSpec) -> NodeSpec:
    """Add a node type to the registry (``texgraph.core.spec.register``, which refuses malformed
    declarations with a ValueError naming the node type); a type name already registered is
    refused saying by whom (built in, or which plugin)."""
    if spec.type in REGISTRY:
        owner = origin(spec.type)
        by = "built in" if owner is None else f"by the plugin {owner!r}"
        raise ValueError(f"node type {spec.type!r} is already registered ({by})")
    return register(spec)


def report() -> dict[str, Any]:
    """``{"enabled", "loaded": [{name, module, distribution, nodes}], "failed": [{name,
    module, distribution, error}]}``."""
    return {"enabled": enabled(), "loaded": [p.describe() for p in loaded()],
            "failed": [p.describe() for p in failures()]}


def lines() -> list[str]:
    """One human line per plugin, failures last; a note when loading is disabled; nothing
    when no plugin is installed."""
    if not enabled():
        return [f"plugins: disabled ({ENV}={os.environ.get(ENV, '').strip()})"]
    return [str(p) for p in loaded()] + [str(p) for p in failures()]
