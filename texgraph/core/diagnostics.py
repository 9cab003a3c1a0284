"""Warnings raised while evaluating, collected per evaluation and reported in its stats.

The engine opens a ``collect()`` scope around an evaluation and sets the current node id; a
node adapter calls ``warn("...")`` and the message is recorded as ``"node 'id': ..."``.
Context variables keep concurrent evaluations (threads) apart.
"""

from __future__ import annotations

import contextlib
from contextvars import ContextVar

_sink: ContextVar[list[str] | None] = ContextVar("texgraph_warnings", default=None)
_node: ContextVar[str | None] = ContextVar("texgraph_node", default=None)


def warn(message: str) -> None:
    sink = _sink.get()
    node = _node.get()
    text = f"node {node!r}: {message}" if node else message
    if sink is not None and text not in sink:
        sink.append(text)


@contextlib.contextmanager
def collect():
    """Collect warnings raised inside the block into the yielded list."""
    sink: list[str] = []
    token = _sink.set(sink)
    try:
        yield sink
    finally:
        _sink.reset(token)


@contextlib.contextmanager
def current_node(node_id: str):
    token = _node.set(node_id)
    try:
        yield
    finally:
        _node.reset(token)
