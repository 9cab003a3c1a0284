"""SHA-256 digests of every example's bakes and renders, to show behaviour is bit-identical.

For each ``examples/*.json``: a 64 x 64 bake of the channels the graph sets at time 0 and at
time 0.5 (animated graphs differ there), and a 64 x 64 linear (float32) render of the default
scene at the same two times. Each array is digested with its dtype and shape. Written to
``tests/data/example_digests.json`` by ``python tools/example_digests.py --write`` (done once,
on the code before a refactoring); tests/test_declarations.py recomputes and compares.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DIGESTS = ROOT / "tests" / "data" / "example_digests.json"
SIZE = 64
TIMES = (0.0, 0.5)


def digest(arr) -> str:
    """SHA-256 of an array's dtype, shape and C-order bytes."""
    import numpy as np

    a = np.ascontiguousarray(arr)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def compute(examples: Path = ROOT / "examples") -> dict[str, dict[str, str]]:
    """{example name: {"bake t=0 diffuse": sha256, ..., "render t=0": sha256, ...}}."""
    import texgraph
    from texgraph.core.engine import Engine

    out: dict[str, dict[str, str]] = {}
    for path in sorted(examples.glob("*.json")):
        graph = texgraph.load(path)
        engine = Engine()  # a fresh cache per example: nothing carries over
        entry: dict[str, str] = {}
        for t in TIMES:
            maps = texgraph.bake(graph, SIZE, SIZE, time=t, engine=engine)
            for ch in sorted(maps):
                entry[f"bake t={t:g} {ch}"] = digest(maps[ch])
            img = texgraph.render(graph, width=SIZE, height=SIZE, time=t, output="linear",
                                  engine=engine)
            entry[f"render t={t:g}"] = digest(img)
        out[path.stem] = entry
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"write {DIGESTS.relative_to(ROOT)}")
    args = ap.parse_args()
    now = compute()
    if args.write:
        DIGESTS.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"wrote {DIGESTS}")
        return 0
    stored = json.loads(DIGESTS.read_text())
    diff = sorted(f"{name}: {key}" for name in stored.keys() | now.keys()
                  for key in stored.get(name, {}).keys() | now.get(name, {}).keys()
                  if stored.get(name, {}).get(key) != now.get(name, {}).get(key))
    for line in diff:
        print("differs:", line)
    print("bit-identical" if not diff else f"{len(diff)} digests differ")
    return 1 if diff else 0


if __name__ == "__main__":
    raise SystemExit(main())
