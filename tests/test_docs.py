"""Docs generated from the registry (docs/nodes.md) and from the docstrings (docs/api.md) are
current; README starts with the two commands; every relative link and image in README.md and
docs/ names a file that exists."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))


def test_node_reference_is_generated_from_the_registry():
    from gen_docs import node_reference

    current = (ROOT / "docs" / "nodes.md").read_text()
    assert current == node_reference(), "docs/nodes.md is stale: run `make docs`"


def test_api_reference_is_generated_from_the_docstrings():
    from gen_api_docs import api_reference

    import texgraph

    text = api_reference()  # pdoc missing fails here: it is in the dev extra
    current = (ROOT / "docs" / "api.md").read_text()
    assert current == text, "docs/api.md is stale: run `make docs`"
    for name in texgraph.__all__:  # every public name, with its signature and docstring
        assert f"## `texgraph.{name}" in text, name
    assert " at 0x" not in text and str(ROOT) not in text  # no addresses, no local paths


def test_readme_opens_with_make_run_and_make_test():
    lines = (ROOT / "README.md").read_text().splitlines()
    block = lines[lines.index("```sh") + 1: lines.index("```sh") + 3]
    assert block[0].startswith("make run") and block[1].startswith("make test")


def test_relative_links_and_images_in_the_docs_exist():
    import re

    root = ROOT
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    missing = []
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if "://" in target or target.startswith(("#", "mailto:")):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if not path.exists():
                missing.append(f"{page.relative_to(root)}: {target}")
    assert not missing, "links to files that do not exist: " + ", ".join(missing)
