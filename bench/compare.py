"""Two revisions' benchmarks in one run, interleaved, as speed-ups with their spread.

    python bench/compare.py BASE [HEAD] [--rounds 5] [--bench "render.py ARGS"] ...
        [--threads N] [--columns "total ms,fps"] [--rows REGEX] [--timeout S]
        [--out FILE.md] [--json FILE.json] [--repo DIR]
    make compare BASE=0d4474e BENCH="noise.py --no-startup --runs 5"

BASE and HEAD are git revisions of the repository holding the current folder (``--repo``);
without HEAD, the working tree as it is now (HEAD's commit plus the uncommitted changes and
untracked, not ignored files, copied when the run starts; the output says so). Each side
is a throw-away ``git worktree add --detach`` in one temporary folder, with its own
``NUMBA_CACHE_DIR`` (one side's compiled kernels never serve the other), removed at the end,
also after an error, Ctrl-C or SIGTERM.

A ``--bench`` is a script and its arguments: ``bench/SCRIPT`` of the side's worktree (else
SCRIPT relative to its root), run by this Python with the worktree as current folder and
first on PYTHONPATH. Default: ``noise.py --no-startup --runs 5``. Each bench runs once per
side unmeasured (compilation into that side's cache), then ``--rounds`` rounds: in each,
every bench once on each side, in a fresh process, BASE first in odd rounds and HEAD first
in even ones (ABBA). The environment is the same for both; TEXGRAPH_THREADS passes through,
``--threads N`` sets it.

Each run's printed tables are parsed by bench/_tables.py (pipe and space-aligned tables);
every (table, row, column) with values on both sides is reported: the median of BASE's and
of HEAD's rounds, HEAD/BASE of the medians, and the speed-up, >1 when HEAD is faster:
BASE/HEAD for "lower is better" columns (times: a unit word ms, s, us, ns, seconds, ...;
memory: MiB, MB, ...), HEAD/BASE for the others that name a rate or ratio (fps, .../s,
"vs", x, ratio, speed-up). Columns that are neither (``threads``) show HEAD/BASE marked
"?". The spread is the 25-75 % range (linear interpolation) and the min-max of the per-round
speed-ups (round i: HEAD_i against BASE_i), so noise shows as a range around 1.0. Each
bench's process wall time is reported too (table "(process)"). The load average is printed
at the start and the end. Progress goes to stderr, the Markdown report to stdout (and
``--out``); ``--json`` writes every per-round value.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _tables import parse_tables  # noqa: E402

DEFAULT_BENCH = "noise.py --no-startup --runs 5"
PROCESS_TABLE = "(process)"
_TIME = re.compile(r"(?<![/\w])(ms|s|sec|secs|seconds|us|µs|ns|min|mib|gib|kib|mb|gb|kb|rss)"
                   r"(?!\w)|time|latency|memory|peak", re.I)
_RATE = re.compile(r"/\s*s\b|\bper\s+s|fps|rate|speed|ratio|\bvs\b|(?<!\w)x(?!\w)|"
                   r"throughput|samples", re.I)


def direction(column: str) -> str:
    """``"lower"`` (times, memory), ``"higher"`` (rates, ratios) or ``"?"`` for a column."""
    if _RATE.search(column):
        return "higher"
    if _TIME.search(column):
        return "lower"
    return "?"


def quantile(xs: list[float], q: float) -> float:
    """The q-quantile (0..1) of xs by linear interpolation between order statistics."""
    s = sorted(xs)
    pos = q * (len(s) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def summarize(base: list, head: list, better: str) -> dict | None:
    """Medians, HEAD/BASE of the medians and the speed-up with its spread from per-round
    values (None: that side's run failed or lacked the cell). None without values on both
    sides. Speed-up: BASE/HEAD when lower is better, else HEAD/BASE."""
    b = [v for v in base if v is not None]
    h = [v for v in head if v is not None]
    if not b or not h:
        return None
    mb, mh = statistics.median(b), statistics.median(h)
    lower = better == "lower"

    def speed(vb, vh):
        if vb == 0 or vh == 0:
            return None
        return vb / vh if lower else vh / vb

    per = [s for s in (speed(x, y) for x, y in zip(base, head, strict=True)
                       if x is not None and y is not None) if s is not None]
    out = {"base_median": mb, "head_median": mh, "n": len(per),
           "ratio": mh / mb if mb else None, "speedup": speed(mb, mh)}
    if per:
        out.update(q25=quantile(per, 0.25), q75=quantile(per, 0.75), min=min(per), max=max(per))
    return out


def _git(repo, *args, check=True) -> str:
    r = subprocess.run(["git", "--no-optional-locks", "-C", str(repo), *args],
                       capture_output=True, text=True)
    if check and r.returncode:
        raise SystemExit(f"compare.py: git {' '.join(args)} failed: {r.stderr.strip()}")
    return r.stdout


class Side:
    """One revision checked out in a throw-away worktree, with its own kernel cache."""

    def __init__(self, name: str, repo: Path, rev: str | None, tmp: Path):
        self.name, self.repo, self.rev = name, repo, rev
        self.root, self.cache = tmp / name.lower(), tmp / f"{name.lower()}-numba-cache"
        commit = _git(repo, "rev-parse", "--verify", "--quiet", f"{rev or 'HEAD'}^{{commit}}",
                      check=False).strip()
        if not commit:
            raise SystemExit(f"compare.py: {name} {rev!r} is not a commit of {repo}")
        self.label = _git(repo, "log", "-1", "--format=%h %s", commit).strip()
        self.commit = commit
        self.added = False

    def create(self) -> None:
        self.cache.mkdir(parents=True)
        _git(self.repo, "worktree", "add", "--detach", "--quiet", str(self.root), self.commit)
        self.added = True
        if self.rev is not None:
            return
        diff = subprocess.run(["git", "--no-optional-locks", "-C", str(self.repo), "diff",
                               "HEAD", "--binary"], capture_output=True, check=True).stdout
        if diff:
            r = subprocess.run(["git", "-C", str(self.root), "apply", "--binary",
                                "--whitespace=nowarn", "-"], input=diff, capture_output=True)
            if r.returncode:
                raise SystemExit("compare.py: could not copy the uncommitted changes: "
                                 + r.stderr.decode(errors="replace").strip())
        files = _git(self.repo, "ls-files", "--others", "--exclude-standard", "-z").split("\0")
        changed = _git(self.repo, "diff", "HEAD", "--name-only").split()
        for f in filter(None, files):
            dst = self.root / f
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(self.repo / f, dst, follow_symlinks=False)
        n = len(changed) + len([f for f in files if f])
        self.label += (f" + the working tree's uncommitted changes ({n} files, as of the start"
                       " of this run)" if n else " (working tree, no uncommitted changes)")

    def remove(self) -> None:
        if self.added:
            _git(self.repo, "worktree", "remove", "--force", str(self.root), check=False)
            self.added = False
        shutil.rmtree(self.root, ignore_errors=True)

    def command(self, bench: str) -> list[str]:
        words = shlex.split(bench)
        for path in (self.root / "bench" / words[0], self.root / words[0]):
            if path.is_file():
                return [sys.executable, str(path), *words[1:]]
        raise SystemExit(f"compare.py: bench {words[0]!r} not found in {self.name} "
                         f"({self.label}): no bench/{words[0]} or {words[0]} there")

    def env(self, threads: int | None) -> dict[str, str]:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(self.cache))
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(self.root),
                                                          os.environ.get("PYTHONPATH")]))
        if threads:
            env["TEXGRAPH_THREADS"] = str(threads)
        return env


def run_bench(side: Side, bench: str, threads, timeout) -> tuple[dict | None, float]:
    """One run of ``bench`` on ``side`` in a fresh process: (parsed tables or None when it
    failed, wall seconds)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(side.command(bench), cwd=side.root, env=side.env(threads),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(p)
        out, err = p.communicate()
        err += f"\n(killed after {timeout} s)"
    except BaseException:  # Ctrl-C, SIGTERM: the bench and what it started go too
        _kill(p)
        p.wait()
        raise
    wall = time.perf_counter() - t0
    if p.returncode:
        tail = "\n".join(err.strip().splitlines()[-8:])
        print(f"  {bench} on {side.name} failed (exit {p.returncode}):\n{tail}",
              file=sys.stderr)
        return None, wall
    return parse_tables(out), wall


def _kill(p: subprocess.Popen) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def measure(sides, benches, rounds, threads, timeout) -> dict:
    """{bench: {table: {row: {column: {side name: [value per round]}}}}} (None: missing)."""
    data: dict = {b: {} for b in benches}
    for b in benches:
        for s in sides:
            print(f"warm-up: {b} on {s.name} ...", end=" ", file=sys.stderr, flush=True)
            _, wall = run_bench(s, b, threads, timeout)
            print(f"  {wall:.1f} s", file=sys.stderr, flush=True)
    for r in range(rounds):
        order = sides if r % 2 == 0 else sides[::-1]
        for b in benches:
            for s in order:
                print(f"round {r + 1}/{rounds}: {b} on {s.name} ...", end=" ", file=sys.stderr,
                      flush=True)
                tables, wall = run_bench(s, b, threads, timeout)
                print(f"  {wall:.1f} s", file=sys.stderr, flush=True)
                if tables is None:  # failed: no values of this round for this side
                    continue
                tables = {**tables, PROCESS_TABLE: {"whole run": {"wall s": wall}}}
                for t, rows in tables.items():
                    for row, cols in rows.items():
                        for c, v in cols.items():
                            cell = data[b].setdefault(t, {}).setdefault(row, {}).setdefault(
                                c, {x.name: [None] * rounds for x in sides})
                            cell[s.name][r] = v
    return data


def _f(v, fmt="{:.4g}") -> str:
    return "n/a" if v is None else fmt.format(v)


def _norm(s: str) -> str:
    return " ".join(s.lower().split())


def report(data, sides, rounds, columns, rows_re, load0, load1, threads) -> tuple[str, list]:
    """The Markdown report and the result records (for --json)."""
    base, head = sides
    env_threads = threads or os.environ.get("TEXGRAPH_THREADS")
    out = [f"# bench/compare.py: BASE {base.label.split()[0]} vs HEAD {head.label.split()[0]}",
           "", f"- BASE: {base.label}", f"- HEAD: {head.label}",
           f"- {rounds} rounds, ABBA (BASE first in odd rounds), each bench in a fresh process,"
           " after one unmeasured warm-up run per side (own NUMBA_CACHE_DIR per side); "
           f"TEXGRAPH_THREADS={env_threads or 'unset'}, {os.cpu_count()} cores",
           "- load average (1/5/15 min): start " + " ".join(f"{x:.2f}" for x in load0)
           + ", end " + " ".join(f"{x:.2f}" for x in load1),
           "- speed-up > 1: HEAD faster; BASE/HEAD for lower-is-better columns (↓), HEAD/BASE"
           " for rates (↑); ? = neither (HEAD/BASE shown). Spread: 25-75 % and min-max of the"
           " per-round speed-ups; n = rounds with both values."]
    if rounds % 2:
        out.append("- note: an odd number of rounds, so BASE went first once more than HEAD; an"
                   " even number cancels a load trend")
    if max(load0[0], load1[0]) > (os.cpu_count() or 1):
        out.append("- note: the 1-min load average exceeded the core count: expect wide spreads")
    out.append("")
    want = {_norm(c) for c in columns.split(",")} if columns else None
    records, one_sided = [], []
    for bench, tables in data.items():
        out += [f"## {bench}", ""]
        for table, rows in tables.items():
            lines = []
            for row, cols in rows.items():
                proc = table == PROCESS_TABLE
                if not proc and rows_re and not re.search(rows_re, row):
                    continue
                for col, vals in cols.items():
                    if not proc and want is not None and _norm(col) not in want:
                        continue
                    better = direction(col)
                    s = summarize(vals[base.name], vals[head.name], better)
                    if s is None:
                        one_sided.append(f"{bench} / {table} / {row} / {col}")
                        continue
                    records.append(dict(bench=bench, table=table, row=row, column=col,
                                        better=better, base=vals[base.name],
                                        head=vals[head.name], **s))
                    arrow = {"lower": "↓", "higher": "↑"}[better] if better != "?" else "?"
                    lines.append(
                        f"| {row} | {col} | {arrow} | {_f(s['base_median'])} | "
                        f"{_f(s['head_median'])} | {_f(s['ratio'], '{:.3f}')} | "
                        f"**{_f(s['speedup'], '{:.3f}')}** | {_f(s.get('q25'), '{:.3f}')}–"
                        f"{_f(s.get('q75'), '{:.3f}')} | {_f(s.get('min'), '{:.3f}')}–"
                        f"{_f(s.get('max'), '{:.3f}')} | {s['n']} |")
            if lines:
                out += [f"### {table}", "",
                        "| row | column | better | BASE | HEAD | HEAD/BASE | speed-up | "
                        "25–75 % | min–max | n |", "|---|---|---|---|---|---|---|---|---|---|",
                        *lines, ""]
    if one_sided:
        out += [f"Cells with values on one side only ({len(one_sided)}): "
                + "; ".join(one_sided[:10]) + (" ..." if len(one_sided) > 10 else ""), ""]
    return "\n".join(out), records


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("base", help="git revision of the BASE side")
    ap.add_argument("head", nargs="?", help="git revision of HEAD (default: the working tree)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--bench", action="append", help=f"script + args (default: "
                    f"{DEFAULT_BENCH!r}); repeatable")
    ap.add_argument("--threads", type=int, help="TEXGRAPH_THREADS for every run")
    ap.add_argument("--columns", help='comma-separated column names, e.g. "total ms,fps"')
    ap.add_argument("--rows", help="regular expression a row label must contain")
    ap.add_argument("--timeout", type=float, help="seconds one bench run may take")
    ap.add_argument("--out", help="also write the Markdown report here")
    ap.add_argument("--json", help="write every per-round value here")
    ap.add_argument("--repo", default=".", help="a folder of the git repository (default: .)")
    a = ap.parse_args(argv)
    if a.rounds < 1:
        ap.error("--rounds must be at least 1")
    if a.threads is not None and a.threads < 1:
        ap.error("--threads must be at least 1")
    if a.rows:
        try:
            re.compile(a.rows)
        except re.error as e:
            ap.error(f"--rows is not a regular expression: {e}")
    benches = a.bench or [DEFAULT_BENCH]
    if any(not b.strip() for b in benches):
        ap.error("--bench must name a script")
    repo = Path(_git(a.repo, "rev-parse", "--show-toplevel").strip())
    load0 = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="texgraph-compare-"))
    sides = [Side("BASE", repo, a.base, tmp), Side("HEAD", repo, a.head, tmp)]
    old = signal.signal(signal.SIGTERM, _interrupt)
    try:
        for s in sides:
            s.create()
            for b in benches:
                s.command(b)  # every script exists on both sides before any run
        data = measure(sides, benches, a.rounds, a.threads, a.timeout)
    except KeyboardInterrupt:
        print("\ncompare.py: interrupted; the worktrees are removed", file=sys.stderr)
        return 130
    finally:
        for s in sides:
            s.remove()
        _git(repo, "worktree", "prune", check=False)
        shutil.rmtree(tmp, ignore_errors=True)
        signal.signal(signal.SIGTERM, old)
    text, records = report(data, sides, a.rounds, a.columns, a.rows, load0, os.getloadavg(),
                           a.threads)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    if a.json:
        Path(a.json).write_text(json.dumps({
            "base": sides[0].label, "head": sides[1].label, "rounds": a.rounds,
            "results": records}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
