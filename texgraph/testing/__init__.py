"""Testing texgraph graphs with pytest (the plugin is loaded automatically: pytest11).

>>> from texgraph.testing import assert_bake_matches, assert_render_matches
>>> def test_marble():                                          # doctest: +SKIP
...     assert_bake_matches("marble.json", "golden/marble", size=(128, 128))
...     assert_render_matches("marble.json", "golden/marble", tolerance={"delta_e": 1.0})

Goldens, metrics and the failure report: golden.py and compare.py; the plugin's options
(``--texgraph-update``, ``--texgraph-artifacts``, ``--texgraph-validate``) and the
``texgraph_engine`` fixture: plugin.py; a complete user test file: docs/testing.md.
"""

from .compare import Comparison, Tolerance, linear_to_lab
from .golden import GoldenMismatch, assert_bake_matches, assert_render_matches
from .plugin import RecordingEngine

__all__ = ["assert_bake_matches", "assert_render_matches", "Tolerance", "Comparison",
           "GoldenMismatch", "RecordingEngine", "linear_to_lab"]
