"""The editor screenshot in README.md and docs/editor.md: the `layered` example in the
node editor, one node selected, in headless Chromium (Debian's, driven by Playwright).

    .venv/bin/python tools/editor_screenshot.py   # writes docs/figures/editor_layered.png
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from server.process import ServerProcess  # noqa: E402

OUT = ROOT / "docs" / "figures" / "editor_layered.png"
ED = "window.texgraphEditor"


def main() -> None:
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        proc = ServerProcess(cli=True, log=Path(tmp) / "serve.log", env={"TEXGRAPH_THREADS": "2"})
        try:
            proc.wait_ready(warm=True, timeout=900)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path="/usr/bin/chromium",
                                            args=["--headless", "--no-sandbox", "--disable-gpu"])
                page = browser.new_page(viewport={"width": 1600, "height": 900})
                page.goto(proc.url + "/#example=layered")
                page.wait_for_function(f"{ED} && {ED}.nodeIds().includes('stack')",
                                       timeout=60_000)
                page.evaluate(f"{ED}.ready()")
                r = page.evaluate(f"{ED}.nodeRect('moss_noise')")
                page.mouse.click(r["x"] + r["width"] / 2, r["y"] + 8)
                page.wait_for_function(f"{ED}.thumbnails().length >= {ED}.nodeIds().length",
                                       timeout=60_000)
                page.evaluate(f"{ED}.ready()")
                page.mouse.move(5, 5)
                OUT.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(OUT))
                browser.close()
        finally:
            proc.stop(timeout=10)
    print(f"wrote {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
