"""bench/compare.py and its table parser bench/_tables.py: the parser on real lines printed by
bench/render.py and bench/noise.py, the statistics on synthetic rounds (checked against
numpy.percentile), and whole runs on a tiny git repository with a fake bench whose numbers
are known (speed-up, ABBA order, warm-up not counted, one kernel cache per side, worktrees
removed, also after SIGTERM)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parent.parent / "bench"
sys.path.insert(0, str(BENCH))

import _tables  # noqa: E402
import compare  # noqa: E402

RENDER_OUT = """\
threads: 2 (TEXGRAPH_THREADS=None), median of 7 runs

example graphs, 512x512 sphere preview, srgb8 (engine: texgraph.render)
case                               geometry ms evaluate ms shade ms  post ms total ms      fps
marble: warm                           0.17     0.83    10.59     3.51    15.78     63.4
wood: one-param graph edit             0.12   275.57    13.01     3.08   294.67      3.4
wood: light-only edit: failed: ValueError: something 3 went wrong

shade + post, 123624 visible points: ours 17.16 ms, numpy peer 59.13 ms, ratio peer/ours 3.4x

mesh primary visibility, 512x512 rays (median of 7 casts)
triangles method           build ms    cast ms (split)
    99224 numba BVH            53.1       61.8
          numba raster            -       24.5
          Embree (ids)        153.3       52.6       27.0 (2 threads)
   998000 numba BVH           792.2      132.6
          numba raster            -      106.0

mesh (100k triangles) vs analytic sphere, 512x512, srgb8 (runs interleaved)
case                               geometry ms evaluate ms shade ms  post ms total ms      fps
sphere: warm                           0.18     0.87    12.29     4.39    17.40     57.5
mesh 100k: warm                        0.21     0.89    10.68     3.96    15.78     63.4 x0.91
"""

NOISE_OUT = """\
1024x1024 samples, 3-D Perlin fBm, 6 octaves, median of 5 runs, 2 cores

| implementation                                 | threads | Msamples/s | vs FastNoiseLite | note
|------------------------------------------------|---------|------------|------------------|-----
| texgraph.noise.fbm3 (2 threads)                |    0.85 |       3.40 |            1.05x |
| FastNoiseLite Perlin fBm (gen_from_coords)     |    0.99 |       3.25 |            1.00x | float32
| NumPy vectorised Perlin fBm (float64)          |    0.71 |       0.27 |            0.08x | 1/8

threads = process CPU time / wall time. FastNoiseLite: 0.99, i.e. single-threaded
sanity: texgraph fbm3 (float32) vs the NumPy float64 fBm: max |diff| 3.7e-07
"""


def test_space_aligned_tables_of_render_py():
    t = _tables.parse_tables(RENDER_OUT)
    assert list(t) == ["example graphs, 512x512 sphere preview, srgb8 (engine: texgraph.render)",
                       "mesh primary visibility, 512x512 rays (median of 7 casts)",
                       "mesh (100k triangles) vs analytic sphere, 512x512, srgb8 (runs "
                       "interleaved)"]
    ex = t["example graphs, 512x512 sphere preview, srgb8 (engine: texgraph.render)"]
    assert ex["marble: warm"] == {"geometry ms": 0.17, "evaluate ms": 0.83, "shade ms": 10.59,
                                  "post ms": 3.51, "total ms": 15.78, "fps": 63.4}
    assert ex["wood: one-param graph edit"]["evaluate ms"] == 275.57
    assert len(ex) == 2  # the failure message is no row
    vis = t["mesh primary visibility, 512x512 rays (median of 7 casts)"]
    assert vis["99224 numba BVH"] == {"build ms": 53.1, "cast ms": 61.8}
    assert vis["numba raster"] == {"cast ms": 24.5}  # "-" holds the build column's place
    assert vis["numba raster #2"] == {"cast ms": 106.0}
    assert vis["Embree (ids)"] == {"build ms": 153.3, "cast ms": 52.6, "(split)": 27.0}
    mesh = t["mesh (100k triangles) vs analytic sphere, 512x512, srgb8 (runs interleaved)"]
    assert mesh["mesh 100k: warm"]["total ms"] == 15.78
    assert mesh["mesh 100k: warm"]["col 8"] == 0.91  # a number beyond the header


def test_pipe_tables_of_noise_py():
    t = _tables.parse_tables(NOISE_OUT)
    assert list(t) == ["1024x1024 samples, 3-D Perlin fBm, 6 octaves, median of 5 runs, 2 cores"]
    rows = t["1024x1024 samples, 3-D Perlin fBm, 6 octaves, median of 5 runs, 2 cores"]
    assert rows["texgraph.noise.fbm3 (2 threads)"] == {
        "threads": 0.85, "Msamples/s": 3.40, "vs FastNoiseLite": 1.05}
    assert rows["NumPy vectorised Perlin fBm (float64)"]["vs FastNoiseLite"] == 0.08
    assert len(rows) == 3


def test_tables_without_a_title_repeated_and_garbage():
    text = "| a | b ms |\n| x | 1 |\n| x | 2 |\n\nno table here 12 34\n| a | b ms |\n| y | nan |\n"
    t = _tables.parse_tables(text)
    assert t == {"a | b ms": {"x": {"b ms": 1.0}, "x #2": {"b ms": 2.0}}}  # y: no value
    assert _tables.parse_tables("just some prose\nmore prose 3.5 ms, then 4\n") == {}


@pytest.mark.parametrize("token,value", [
    ("12", 12.0), ("-1.5e3", -1500.0), ("1.23x", 1.23), ("x1.26", 1.26), ("45%", 45.0),
    ("12.3ms", 12.3), ("(0.5)", 0.5), ("512x512", None), ("(2", None), ("nan", None),
    ("inf", None), ("1e999", None), ("100k:", None), ("v1", None)])
def test_number_tokens(token, value):
    assert _tables.number(token) == value


@pytest.mark.parametrize("column,better", [
    ("total ms", "lower"), ("wall s", "lower"), ("seconds", "lower"), ("peak MiB", "lower"),
    ("fps", "higher"), ("Msamples/s", "higher"), ("vs FastNoiseLite", "higher"),
    ("speed-up", "higher"), ("requests per s", "higher"), ("threads", "?")])
def test_column_direction(column, better):
    assert compare.direction(column) == better


def test_statistics_on_synthetic_rounds():
    base = [10.0, 10.0, 10.0, 10.0, 12.0]
    head = [5.0, 4.0, 10.0, 8.0, None]  # round 5: HEAD's run failed
    s = compare.summarize(base, head, "lower")
    per = np.array([2.0, 2.5, 1.0, 1.25])
    assert s["n"] == 4
    assert s["base_median"] == 10.0 and s["head_median"] == 6.5
    assert s["ratio"] == pytest.approx(0.65) and s["speedup"] == pytest.approx(10 / 6.5)
    assert s["q25"] == pytest.approx(np.percentile(per, 25))
    assert s["q75"] == pytest.approx(np.percentile(per, 75))
    assert (s["min"], s["max"]) == (1.0, 2.5)
    r = compare.summarize([100.0, 50.0, 80.0], [200.0, 150.0, 80.0], "higher")  # rates
    assert r["speedup"] == pytest.approx(150 / 80) and r["max"] == pytest.approx(3.0)
    assert compare.summarize([1.0], [None], "lower") is None
    for q in (0.0, 0.1, 0.5, 0.9, 1.0):
        xs = [3.0, 1.0, 7.0, 2.0, 9.5, 4.0]
        assert compare.quantile(xs, q) == pytest.approx(np.percentile(xs, 100 * q))


FAKE = """\
import json, os, sys, time
from pathlib import Path
SIDE = "{side}"
count = Path("runs.txt")
k = int(count.read_text()) if count.exists() else 0
count.write_text(str(k + 1))
with open(os.environ["FAKE_LOG"], "a") as f:
    f.write(json.dumps([SIDE, k, os.environ["NUMBA_CACHE_DIR"], os.getcwd(),
                        os.environ.get("TEXGRAPH_THREADS"), os.getpid()]) + "\\n")
if os.environ.get("FAKE_FAIL") == f"{{SIDE}}{{k}}":
    sys.exit(3)
if os.environ.get("FAKE_SLEEP"):
    time.sleep(float(os.environ["FAKE_SLEEP"]))
ms = {values}[k] if k < {n} else 1.0
print("fake timings")
print(f"{{'case':<12}} {{'total ms':>9}} {{'fps':>8}}  note")
print(f"{{'warm':<12}} {{ms:9.2f}} {{1000 / ms:8.1f}}  (text)")
print("| name | Msamples/s |")
print(f"| fbm | {{100 / ms:.3f}} |")
"""


def _git(repo, *args):
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.com", "-C",
                    str(repo), *args], check=True, capture_output=True)


@pytest.fixture
def tiny_repo(tmp_path):
    """A git repo: commit 1's bench prints 10 ms every run, commit 2's 4, 5, 6 ms in rounds
    1-3 (1000 ms in its warm-up run, which must not count)."""
    repo = tmp_path / "repo"
    (repo / "bench").mkdir(parents=True)
    _git(repo, "init", "-q")
    (repo / "bench" / "fake.py").write_text(FAKE.format(side="base", values=[1000, 10, 10, 10],
                                                        n=4))
    _git(repo, "add", "-A")
    _git(repo, "commit", "-qm", "base side")
    (repo / "bench" / "fake.py").write_text(FAKE.format(side="head", values=[1000, 4, 5, 6],
                                                        n=4))
    _git(repo, "commit", "-qam", "head side")
    return repo


def _compare(repo, tmp_path, *args, **popen):
    env = dict(os.environ, FAKE_LOG=str(tmp_path / "log.jsonl"), TEXGRAPH_THREADS="5",
               TMPDIR=str(tmp_path))
    env.update(popen.pop("env", {}))
    cmd = [sys.executable, str(BENCH / "compare.py"), *args]
    if popen.pop("background", False):
        return subprocess.Popen(cmd, cwd=repo, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=60)


def _log(tmp_path):
    return [json.loads(s) for s in (tmp_path / "log.jsonl").read_text().splitlines()]


def _worktrees(repo):
    out = subprocess.run(["git", "-C", str(repo), "worktree", "list"], capture_output=True,
                         text=True, check=True).stdout
    return out.strip().splitlines()


def test_two_commits_end_to_end(tiny_repo, tmp_path):
    r = _compare(tiny_repo, tmp_path, "HEAD~1", "HEAD", "--rounds", "3", "--bench", "fake.py",
                 "--json", str(tmp_path / "out.json"), "--out", str(tmp_path / "out.md"))
    assert r.returncode == 0, r.stderr
    res = {(x["table"], x["row"], x["column"]): x
           for x in json.loads((tmp_path / "out.json").read_text())["results"]}
    total = res[("fake timings", "warm", "total ms")]
    assert total["base"] == [10.0] * 3 and total["head"] == [4.0, 5.0, 6.0]
    assert total["better"] == "lower" and total["speedup"] == pytest.approx(2.0)
    assert (total["min"], total["max"]) == (pytest.approx(10 / 6), pytest.approx(2.5))
    assert res[("fake timings", "warm", "fps")]["speedup"] == pytest.approx(2.0)
    rate = res[("name | Msamples/s", "fbm", "Msamples/s")]
    assert rate["better"] == "higher" and rate["speedup"] == pytest.approx(2.0)
    assert ("(process)", "whole run", "wall s") in res
    md = (tmp_path / "out.md").read_text()
    assert md.strip() == r.stdout.strip()
    assert "| warm | total ms | ↓ | 10 | 5 | 0.500 | **2.000** |" in md
    assert "head side" in md and "base side" in md and "load average" in md

    log = _log(tmp_path)
    assert [(s, k) for s, k, *_ in log] == [
        ("base", 0), ("head", 0), ("base", 1), ("head", 1), ("head", 2), ("base", 2),
        ("base", 3), ("head", 3)]  # warm-ups, then ABBA
    caches = {s: {c for s2, _, c, *_ in log if s2 == s} for s in ("base", "head")}
    assert len(caches["base"]) == 1 and len(caches["head"]) == 1
    assert caches["base"] != caches["head"]
    assert {t for *_, t, _ in log} == {"5"}  # TEXGRAPH_THREADS passed through
    assert len(_worktrees(tiny_repo)) == 1
    assert not any(Path(cwd).exists() or Path(c).exists() for _, _, c, cwd, *_ in log)

    r = _compare(tiny_repo, tmp_path, "HEAD~1", "HEAD", "--rounds", "1", "--bench", "fake.py",
                 "--threads", "3", "--columns", "fps", "--rows", "^warm$")
    assert r.returncode == 0, r.stderr
    assert "| warm | fps |" in r.stdout and "total ms" not in r.stdout
    assert "Msamples/s" not in r.stdout
    assert _log(tmp_path)[-1][4] == "3"


def test_a_failed_run_leaves_a_gap(tiny_repo, tmp_path):
    r = _compare(tiny_repo, tmp_path, "HEAD~1", "HEAD", "--rounds", "3", "--bench", "fake.py",
                 "--json", str(tmp_path / "out.json"), env={"FAKE_FAIL": "head2"})
    assert r.returncode == 0, r.stderr
    assert "fake.py on HEAD failed (exit 3)" in r.stderr
    res = {(x["table"], x["row"], x["column"]): x
           for x in json.loads((tmp_path / "out.json").read_text())["results"]}
    total = res[("fake timings", "warm", "total ms")]
    assert total["head"] == [4.0, None, 6.0] and total["n"] == 2
    assert total["speedup"] == pytest.approx(2.0)
    assert res[("(process)", "whole run", "wall s")]["head"][1] is None


def test_working_tree_with_uncommitted_changes(tiny_repo, tmp_path):
    fake = tiny_repo / "bench" / "fake.py"
    fake.write_text(fake.read_text().replace("[1000, 4, 5, 6]", "[1000, 2.5, 2.5, 2.5]"))
    (tiny_repo / "bench" / "new.py").write_text(
        "print('t')\nprint('case  wall ms')\nprint('x  7')\n")
    r = _compare(tiny_repo, tmp_path, "HEAD~1", "--rounds", "2", "--bench", "fake.py",
                 "--columns", "total ms")
    assert r.returncode == 0, r.stderr
    assert "uncommitted changes (2 files" in r.stdout
    assert "| warm | total ms | ↓ | 10 | 2.5 | 0.250 | **4.000** |" in r.stdout
    assert len(_worktrees(tiny_repo)) == 1
    out = subprocess.run(["git", "-C", str(tiny_repo), "status", "--porcelain"],
                         capture_output=True, text=True).stdout
    assert out.split() == ["M", "bench/fake.py", "??", "bench/new.py"]  # left as it was


def test_bad_input_names_what_is_wrong(tiny_repo, tmp_path):
    r = _compare(tiny_repo, tmp_path, "nosuchrev", "HEAD", "--bench", "fake.py")
    assert r.returncode != 0 and "BASE 'nosuchrev' is not a commit" in r.stderr
    r = _compare(tiny_repo, tmp_path, "HEAD~1", "HEAD", "--bench", "missing.py --x")
    assert r.returncode != 0 and "bench 'missing.py' not found in BASE" in r.stderr
    assert len(_worktrees(tiny_repo)) == 1
    r = _compare(tiny_repo, tmp_path, "HEAD~1", "--rows", "(")
    assert r.returncode == 2 and "--rows is not a regular expression" in r.stderr


def test_sigterm_removes_the_worktrees_and_the_running_bench(tiny_repo, tmp_path):
    p = _compare(tiny_repo, tmp_path, "HEAD~1", "HEAD", "--bench", "fake.py",
                 background=True, env={"FAKE_SLEEP": "30"})
    log = tmp_path / "log.jsonl"
    deadline = time.monotonic() + 20
    while not (log.exists() and log.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    side, _, cache, cwd, _, pid = _log(tmp_path)[0]
    assert Path(cwd).exists()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=20)
    assert p.returncode == 130 and "interrupted" in err
    assert len(_worktrees(tiny_repo)) == 1 and not Path(cwd).exists()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
