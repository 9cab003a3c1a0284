"""``python -m texgraph.cli``: the ``texgraph`` command."""

import sys

from texgraph.cli import main

if __name__ == "__main__":  # spawned worker processes (Dask's LocalCluster) import this too
    sys.exit(main())
