"""Past one machine: tiled bakes and variant batches on Dask (docs/scale.md).

Needs the ``scale`` extra (dask, distributed, zarr); importing this package works without
it, the functions raise ScaleError naming what to install.

* ``bake_tiled(graph, W, H, tile=...)``: lazy ``{channel: dask.array}``.
* ``bake_to_folder(graph, W, H, folder, tile=..., formats=..., scheduler=..., resume=...)``:
  Zarr / PNG / EXR files written with O(tile) memory per process, resumable.
* ``run_batch(graph, ["node.param=0..99", ...], out_dir=..., combine=...)``: one texture set
  per variant, contact sheets and an index (docs/scale.md, "Variant batches").
* ``connect(scheduler)``: the ``distributed.Client`` both use (threads, processes or
  tcp://HOST:PORT).
"""

from texgraph.scale.batch import run_batch
from texgraph.scale.cluster import ScaleError, connect
from texgraph.scale.tiled import bake_tiled, bake_to_folder
from texgraph.scale.tiles import plan

__all__ = ["ScaleError", "bake_tiled", "bake_to_folder", "connect", "plan", "run_batch"]
