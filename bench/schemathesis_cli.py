"""Schemathesis CLI (`st run`) against the running service over loopback: 0 server errors.

Starts ``uvicorn server.main:app`` (server/process.py's ServerProcess) on a free 127.0.0.1
port (small limits, see LIMITS), runs ``st run <url>/openapi.json --checks
not_a_server_error,...`` with a fixed seed, then counts every request schemathesis sent
(from its NDJSON report) by status, and the server's own "internal error" log lines. Exits
1 if any response was a 5xx, the CLI reported a failure, or fewer than ``--min-requests``
requests were sent.

A ``before_call`` hook (written to a temporary module, loaded with SCHEMATHESIS_HOOKS) maps
3 of 4 schema-valid widths/heights into 1..16 so that generated graphs reach evaluation
instead of all hitting the size limit; the 4th is sent as generated (the limit path).

    python bench/schemathesis_cli.py                      # the full run (all phases)
    python bench/schemathesis_cli.py --max-examples 25 --phases examples,fuzzing  # quick
    python bench/schemathesis_cli.py --json               # one JSON summary line at the end
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from server.process import ServerProcess  # noqa: E402

LIMITS = {"WARMUP": "0", "MAX_SIDE": "64", "MAX_PIXELS": str(64 * 64), "MAX_NODES": "24",
          "MAX_DEPTH": "16", "MAX_OCTAVES": "8", "MAX_IMAGE_BYTES": str(64 << 10),
          "MAX_IMAGE_PIXELS": str(256 * 256), "MAX_WORK": str(16 * 16 * 400),
          "MAX_BODY_BYTES": str(256 << 10), "TIMEOUT_S": "20", "MAX_QUEUE": "64",
          "THREADS": "2"}
CHECKS = ("not_a_server_error,status_code_conformance,content_type_conformance,"
          "response_schema_conformance")
HOOKS = '''
import schemathesis

_n = [0]


@schemathesis.hook
def before_call(ctx, case, **kwargs):
    body = case.body
    if not isinstance(body, dict):
        return
    _n[0] += 1
    if _n[0] % 4 == 0:
        return  # every 4th request keeps its generated size (checks the size limit)
    for key in ("width", "height"):
        v = body.get(key, 256)
        if type(v) is int and 1 <= v <= 16384:
            body[key] = 1 + v % 16
'''


def count_requests(ndjson: Path) -> collections.Counter:
    """Responses by status code (None: no response, a network error) from the NDJSON report."""
    statuses: collections.Counter = collections.Counter()
    with ndjson.open() as f:
        for line in f:
            event = json.loads(line)
            finished = event.get("ScenarioFinished")
            if not finished:
                continue
            for inter in finished["recorder"].get("interactions", {}).values():
                resp = inter.get("response")
                statuses[resp["status_code"] if resp else None] += 1
    return statuses


def run(max_examples: int, phases: str, seed: int, workers: int, st_workers: int,
        max_time: float | None) -> dict:
    st = shutil.which("st", path=str(Path(sys.executable).parent)) or shutil.which("st")
    if st is None:
        raise SystemExit("the schemathesis CLI `st` is not installed")
    with tempfile.TemporaryDirectory(prefix="texgraph-st-") as tmp:
        tmp = Path(tmp)
        (tmp / "texgraph_st_hooks.py").write_text(HOOKS)
        log = tmp / "server.log"
        server = ServerProcess(workers=workers, log=log,
                               env={f"TEXGRAPH_{k}": v for k, v in LIMITS.items()})
        try:
            server.wait_ready(warm=False, timeout=120)
            cmd = [st, "run", f"{server.url}/openapi.json", "--checks", CHECKS,
                   "--max-examples", str(max_examples), "--seed", str(seed), "--phases", phases,
                   "--workers", str(st_workers), "--report", "ndjson", "--report-dir",
                   str(tmp / "report"), "--request-timeout", "60", "--suppress-health-check",
                   "all"]
            if max_time:
                cmd += ["--max-time", str(max_time)]
            env = {**os.environ, "SCHEMATHESIS_HOOKS": "texgraph_st_hooks",
                   "PYTHONPATH": str(tmp)}
            t0 = time.perf_counter()
            done = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True,
                                  timeout=3600)
        finally:
            server.stop(timeout=15)
        seconds = time.perf_counter() - t0
        statuses = count_requests(next((tmp / "report").glob("*.ndjson")))
        server_log = log.read_text(errors="replace")
    server_errors = sum(n for s, n in statuses.items() if s is not None and s >= 500)
    return {"command": " ".join(["st"] + cmd[1:]), "exit_code": done.returncode,
            "requests": sum(statuses.values()), "seconds": round(seconds, 1),
            "server_errors": server_errors, "network_errors": statuses.get(None, 0),
            "statuses": {str(k): v for k, v in sorted(statuses.items(), key=str)},
            "internal_error_log_lines": server_log.count("internal error on"),
            "tail": done.stdout[-1500:] if done.returncode else ""}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-examples", type=int, default=100, help="per operation and phase")
    ap.add_argument("--phases", default="examples,coverage,fuzzing,stateful")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1, help="uvicorn worker processes")
    ap.add_argument("--st-workers", type=int, default=2, help="schemathesis client workers")
    ap.add_argument("--max-time", type=float, default=None, help="seconds for the st run")
    ap.add_argument("--min-requests", type=int, default=1000)
    ap.add_argument("--json", action="store_true", help="print one JSON summary line")
    args = ap.parse_args(argv)
    r = run(args.max_examples, args.phases, args.seed, args.workers, args.st_workers,
            args.max_time)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"command: {r['command']}")
        print(f"{'requests':>9} {'seconds':>8} {'2xx':>6} {'4xx':>6} {'5xx':>4} "
              f"{'net err':>7} {'st exit':>7}")
        by = collections.Counter()
        for s, n in r["statuses"].items():
            by["net" if s == "None" else s[0] + "xx"] += n
        print(f"{r['requests']:>9} {r['seconds']:>8} {by['2xx']:>6} {by['4xx']:>6} "
              f"{r['server_errors']:>4} {r['network_errors']:>7} {r['exit_code']:>7}")
        print("statuses:", ", ".join(f"{k}: {v}" for k, v in r["statuses"].items()))
        if r["tail"]:
            print(r["tail"])
    ok = (r["server_errors"] == 0 and r["exit_code"] == 0 and r["network_errors"] == 0
          and r["internal_error_log_lines"] == 0 and r["requests"] >= args.min_requests)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
