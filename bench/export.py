"""Export every shipped example at --size (1024) as .glb, MaterialX (baked) and a texture set:
wall time per format (medians of --reps, formats interleaved), file sizes, and the Khronos
glTF Validator's counts for each .glb (tests/node/validate.mjs; `make test` installs it).

    python bench/export.py [--size 1024] [--reps 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from texgraph.export import export  # noqa: E402

FORMATS = ("glb", "mtlx", "textures")


def validate(path: Path) -> dict:
    out = subprocess.run(["node", str(ROOT / "tests" / "node" / "validate.mjs"), str(path)],
                         capture_output=True, text=True, timeout=300, check=True)
    issues = json.loads(out.stdout)["issues"]
    return {k: issues[k] for k in ("numErrors", "numWarnings", "numInfos", "numHints")}


def size_of(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.is_dir() \
        else path.stat().st_size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--reps", type=int, default=1)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        export(ROOT / "examples" / "marble.json", "glb", Path(tmp) / "warm.glb", size=16)
        for example in sorted((ROOT / "examples").glob("*.json")):
            times = {f: [] for f in FORMATS}
            for rep in range(args.reps):
                for fmt in FORMATS:
                    out = Path(tmp) / f"{example.stem}-{rep}" / (
                        f"{example.stem}.{fmt}" if fmt != "textures" else example.stem)
                    out.parent.mkdir(exist_ok=True)
                    t0 = time.perf_counter()
                    report = export(example, fmt, out, size=args.size)
                    times[fmt].append(time.perf_counter() - t0)
                    if rep == 0:
                        if fmt == "glb":
                            checked = validate(out)
                            glb_mb = size_of(out) / 1e6
                        if fmt == "mtlx":
                            mtlx_ok = report.get("validation", "?")
            med = {f: statistics.median(v) for f, v in times.items()}
            rows.append((example.stem, med, glb_mb, checked, report["tileable"], mtlx_ok))
    print("| example | .glb s | MaterialX s | textures s | .glb MB | validator errors / "
          "warnings / infos / hints | MaterialX validate | tiles |")
    print("|---|---|---|---|---|---|---|---|")
    for name, med, mb, v, tiles, mx in rows:
        print(f"| {name} | {med['glb']:.2f} | {med['mtlx']:.2f} | {med['textures']:.2f} | "
              f"{mb:.2f} | {v['numErrors']} / {v['numWarnings']} / {v['numInfos']} / "
              f"{v['numHints']} | {mx} | {'yes' if tiles else 'no'} |")
    print(f"\n{args.size}x{args.size}, {args.reps} repetition(s), TEXGRAPH_THREADS as set; "
          "each time includes the bake of that format's maps.")


if __name__ == "__main__":
    main()
