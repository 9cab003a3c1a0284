"""Param declarations shared by several node modules: one declaration of each, so the same
param has the same range, unit and doc on every node that has it.

A node that needs a variant (another default, an ``active_if``) derives it with
``dataclasses.replace`` or ``texgraph.core.spec.when``, never by re-declaring it. Conventions:

* ``SPEED``: w = time * speed is the fourth noise coordinate, in noise cells per second; it
  ``animates`` (non-zero speed makes the node time-dependent).
* ``SEED``: 0 = Ken Perlin's permutation. ``PERIOD``: tile every ``period`` pattern units.
* ``OCTAVES``, ``LACUNARITY``, ``GAIN``: the fractal sum (octave i has frequency
  lacunarity**i and amplitude gain**i). ``OCTAVES`` is capped by the service limit
  ``max_octaves``; a node whose work grows with its octaves declares ``cost=octave_cost``.
* ``AA``: ``auto`` filters with the sample footprint, ``off`` point-samples.
"""

from __future__ import annotations

from texgraph.core.spec import ParamSpec
from texgraph.core.values import SEED_MAX
from texgraph.kernels import gradient_noise as kn

SPEED = ParamSpec(
    name="speed", kind="float", default=0.0,
    doc="animation speed: w = time * speed drives 4-D noise (0 = static, time-independent)",
    min=-1e4, max=1e4, soft_max=4.0, unit="cells/s", animates=True)
SEED = ParamSpec(name="seed", kind="seed", default=0,
                 doc="noise seed (0 = Ken Perlin's permutation)", min=0, max=SEED_MAX)
PERIOD = ParamSpec(name="period", kind="int", default=0,
                   doc="tile the noise every `period` pattern units (0 = no tiling)",
                   min=0, max=65536, soft_max=64, unit="pattern units", advanced=True)
AA = ParamSpec(name="antialias", kind="enum", default="auto",
               doc="auto: filter with the sample footprint; off: point sampling",
               choices=("auto", "off"), advanced=True)
OCTAVES = ParamSpec(name="octaves", kind="float", default=5.0,
                    doc="number of octaves; a fraction blends in the last one",
                    min=0.0, max=float(kn.MAX_OCTAVES), unit="octaves", limit="max_octaves")
LACUNARITY = ParamSpec(name="lacunarity", kind="float", default=2.0,
                       doc="frequency ratio between octaves", min=1.01, max=8.0)
GAIN = ParamSpec(name="gain", kind="float", default=0.5, doc="amplitude ratio between octaves",
                 min=0.0, max=2.0, soft_max=1.0)
FRACTAL = (OCTAVES, LACUNARITY, GAIN)


def octave_cost(params: dict) -> float:
    """Work per sample of a node whose work grows with its octaves: the octaves, at least 1
    (the ``NodeSpec.cost`` of the fractal nodes, wood, marble and domain_warp)."""
    return max(1.0, float(params["octaves"]))
