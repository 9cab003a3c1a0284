"""The web editor's pure ES modules (web/graphdoc.js, history.js, layout.js, search.js) under
node's built-in test runner: every tests/js/*.test.mjs, in one `node --test` run.

The JS tests read the real node registry (the service's GET /api/nodes answer), written here to
a temp file named by TEXGRAPH_REGISTRY_JSON, so no generated fixture is committed to go stale;
and the node-id cases judged by texgraph's own ID_PATTERN (TEXGRAPH_ID_CASES_JSON), so the
editor's id rule is checked against the graph validator's. They also read examples/*.json.

This test fails (it does not skip) when node is missing: `make test` installs Debian's npm and
nodejs (the web-deps rule) before running pytest.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient

from server.main import create_app
from texgraph.core.graph import ID_PATTERN

ROOT = Path(__file__).resolve().parent.parent
JS_TESTS = ROOT / "tests" / "js"
TIMEOUT_S = 180

# Node ids, each judged by ID_PATTERN.fullmatch (a Python `$` alone would let "a\n" through).
ID_CASES = ["a", "A", "_", "_a", "moss_mask", "a-b", "a1", "A_b-9", "x" * 64, "x" * 65, "",
            "1a", "-a", "a.b", "a b", " a", "a ", "a/b", "a:b", "@outputs", "a\n", "\u00e9t\u00e9",
            "caf\u00e9", "\u03a9mega", "\u00df", "\u5c71", "x\u0661", "\u0661x", "a\U0001f600",
            "constructor", "__proto__"]


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.fail("node is missing: the web editor's unit tests (tests/js/) need Node.js "
                    "(>= 18, for `node --test`); `make test` installs Debian's npm and nodejs, or "
                    "run `apt-get install nodejs`")
    out = subprocess.run([node, "--version"], capture_output=True, text=True, timeout=30)
    major = int(out.stdout.strip().lstrip("v").split(".")[0])
    assert major >= 18, f"node {out.stdout.strip()} is too old for `node --test` (need >= 18)"
    return node


def test_web_units(tmp_path):
    node = _node()
    files = sorted(JS_TESTS.glob("*.test.mjs"))
    assert files, f"no *.test.mjs in {JS_TESTS}"

    answer = TestClient(base_url=LOOPBACK, app=create_app()).get("/api/nodes")
    assert answer.status_code == 200, answer.text
    registry = tmp_path / "registry.json"
    registry.write_text(json.dumps(answer.json()), encoding="utf-8")
    cases = tmp_path / "id_cases.json"
    cases.write_text(json.dumps([[i, ID_PATTERN.fullmatch(i) is not None] for i in ID_CASES]),
                     encoding="utf-8")

    env = {**os.environ, "TEXGRAPH_REGISTRY_JSON": str(registry),
           "TEXGRAPH_ID_CASES_JSON": str(cases), "NO_COLOR": "1"}
    # the files rather than the folder: node versions differ in how they expand a folder
    cmd = [node, "--test", "--test-reporter=spec", *(str(f.relative_to(ROOT)) for f in files)]
    try:
        run = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired as e:
        out = [(b or b"").decode(errors="replace") if isinstance(b, bytes) else (b or "")
               for b in (e.stdout, e.stderr)]
        pytest.fail(f"`{' '.join(cmd)}` did not finish in {TIMEOUT_S} s:\n{out[0]}\n{out[1]}")
    report = f"`{' '.join(cmd)}` exited {run.returncode}:\n{run.stdout}\n{run.stderr}"
    if "Cannot use import statement outside a module" in run.stdout + run.stderr:
        report += ("\nweb/package.json does not say \"type\": \"module\", and this node does not "
                   "detect ES module syntax in .js files (node >= 20.19 / 22.7 does)")
    assert run.returncode == 0, report
    assert "# fail 0" in run.stdout or "\u2139 fail 0" in run.stdout, report
