"""``python -m texgraph.cli``: the ``texgraph`` command."""

import sys

from texgraph.cli import main

sys.exit(main())
