"""Screenshots of the report page as a reader sees it: headless Chromium, then tiles.

Builds the report (or takes ``--report DIR``), renders ``report.html`` with
``chromium --headless --screenshot`` at 1280 px wide and cuts the page into tiles
of ``--tile`` px height (PNG) to look at. Writes to ``--out`` (default: a new
temporary directory, outside the checkout) and prints the paths.

Run from the checkout: ``python docs/screenshots.py [--report DIR] [--out DIR]
[--patients N]`` (the armctl it imports is the installed one: an editable install
of this checkout, or ``PYTHONPATH=.``); needs Chromium (``apt-get install
chromium``) and the ``report`` extra.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

WIDTH = 1280


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    raise SystemExit("screenshots.py: no Chromium found; apt-get install chromium")


def screenshot(html: Path, png: Path, height: int) -> None:
    """One screenshot of ``html``, ``WIDTH`` × ``height`` px."""
    with tempfile.TemporaryDirectory(prefix="armctl-chromium-") as profile:
        subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu",
                        "--disable-quic", "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync", "--hide-scrollbars",
                        f"--user-data-dir={profile}", f"--screenshot={png}",
                        f"--window-size={WIDTH},{height}", html.resolve().as_uri()],
                       check=True, capture_output=True, timeout=300)


def tiles(png: Path, out: Path, tile: int) -> list[Path]:
    """Cut ``png`` into tiles of ``tile`` px height, dropping the blank end of the page."""
    import numpy as np
    from PIL import Image

    img = Image.open(png).convert("RGB")
    rows = np.asarray(img).min(axis=(1, 2)) < 250          # rows with any non-white pixel
    bottom = int(np.nonzero(rows)[0][-1]) + 20 if rows.any() else img.height
    paths = []
    for k, top in enumerate(range(0, bottom, tile)):
        path = out / f"page-{k + 1:02d}.png"
        img.crop((0, top, WIDTH, min(top + tile, bottom))).save(path)
        paths.append(path)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=None,
                    help="an existing report directory (default: build one)")
    ap.add_argument("--out", type=Path, default=None,
                    help="directory for the screenshots (default: a new temporary one)")
    ap.add_argument("--patients", type=int, default=1000,
                    help="Monte Carlo patients of the report built (default 1000)")
    ap.add_argument("--height", type=int, default=40000,
                    help="height of the rendered window [px] (longer than the page)")
    ap.add_argument("--tile", type=int, default=1600, help="tile height [px]")
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="armctl-screenshots-"))
    out.mkdir(parents=True, exist_ok=True)
    report = args.report
    if report is None:
        import armctl

        report = out / "report"
        armctl.build_report(out=report, patients=args.patients)
    full = out / "page.png"
    screenshot(report / "report.html", full, args.height)
    for path in tiles(full, out, args.tile):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
