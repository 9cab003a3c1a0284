"""Where compiled kernels are cached (texgraph/kernels/compile_cache.py): NUMBA_CACHE_DIR,
then TEXGRAPH_CACHE_DIR, then next to the sources when writable, else the user's cache."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

from numba.core import config

from texgraph.kernels import compile_cache

ROOT = Path(__file__).resolve().parent.parent
PROBE = ("import texgraph, numba.core.config as c; "
         "from texgraph.kernels.compile_cache import cache_dir; "
         "print(texgraph.CACHE_RULE, c.CACHE_DIR, cache_dir(), sep='|')")


def _probe(**env) -> list[str]:
    full = {k: v for k, v in os.environ.items()
            if k not in ("NUMBA_CACHE_DIR", "TEXGRAPH_CACHE_DIR")}
    full.update(env, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", PROBE], env=full, capture_output=True,
                       text=True, check=True, cwd=ROOT)
    return r.stdout.strip().split("|")


def test_precedence_of_the_environment_variables(tmp_path):
    digest = f"kernels-{compile_cache.source_digest()}"
    rule, numba_dir, shown = _probe()
    assert rule == "in-tree" and numba_dir == shown == str(ROOT / "texgraph" / "__pycache__"
                                                            / digest)  # the checkout is writable
    rule, numba_dir, shown = _probe(TEXGRAPH_CACHE_DIR=str(tmp_path / "tg"))
    assert rule == "TEXGRAPH_CACHE_DIR" and numba_dir == shown == str(tmp_path / "tg" / digest)
    rule, numba_dir, _ = _probe(NUMBA_CACHE_DIR=str(tmp_path / "nb"),
                                TEXGRAPH_CACHE_DIR=str(tmp_path / "tg"))
    assert rule == "NUMBA_CACHE_DIR" and numba_dir == str(tmp_path / "nb")


def test_read_only_package_falls_back_to_the_user_cache(tmp_path, monkeypatch):
    saved = config.CACHE_DIR
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.delenv("TEXGRAPH_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(compile_cache, "_writable", lambda folder: False)
    try:
        assert compile_cache.configure() == "user"
        assert config.CACHE_DIR == str(tmp_path / "texgraph" / "numba" /
                                       f"kernels-{compile_cache.source_digest()}")
        assert compile_cache.cache_dir() == config.CACHE_DIR
    finally:
        config.CACHE_DIR = saved


def test_writable_check_really_writes(tmp_path):
    assert compile_cache._writable(tmp_path / "a" / "b")
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert not compile_cache._writable(blocker / "sub")  # a file is in the way


def test_an_edit_of_any_kernel_source_moves_the_cache(tmp_path):
    """numba alone keys a kernel by its own file; a helper it inlines from another file
    (octave_fade into gradient_noise, say) must also give a fresh cache folder."""
    tree = tmp_path / "texgraph"
    shutil.copytree(ROOT / "texgraph", tree, ignore=shutil.ignore_patterns("__pycache__"))
    before = compile_cache.source_digest(tree)
    assert before == compile_cache.source_digest(ROOT / "texgraph")
    (tree / "server_notes.txt").write_text("not a kernel source")
    (tree / "cli" / "__init__.py").write_text("# the CLI holds no kernels\n")
    assert compile_cache.source_digest(tree) == before
    helper = tree / "kernels" / "octave_fade.py"
    helper.write_text(helper.read_text().replace("X_FULL, X_TOP = -3.0, 2.0",
                                                 "X_FULL, X_TOP = -3.0, 2.5"))
    assert compile_cache.source_digest(tree) != before


def test_old_folders_are_pruned_in_the_package_only(tmp_path, monkeypatch):
    stale, other = tmp_path / "kernels-0000000000000000", tmp_path / "keep-me"
    stale.mkdir()
    other.mkdir()
    now = compile_cache._versioned(tmp_path, prune=False)
    assert stale.is_dir()
    assert compile_cache._versioned(tmp_path, prune=True) == now
    assert not stale.exists() and other.is_dir()
