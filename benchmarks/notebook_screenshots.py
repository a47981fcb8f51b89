"""Screenshots of the executed notebooks as a reader sees them in JupyterLab (not part of CI).

    sudo apt-get install chromium          # Debian's Chromium, /usr/bin/chromium
    pip install playwright==1.63.0         # drives it; no browser download needed
    python benchmarks/notebook_screenshots.py --out results/screenshots

Starts JupyterLab on 127.0.0.1 (a free port, a random token, this repository as its root),
opens each executed notebook of `results/notebooks/` in headless Chromium, and saves one
screenshot per screenful while scrolling through the notebook
(`OUT/<notebook>-<k>.png`), then stops the JupyterLab it started (by its PID). Look at them:
headings apart from their paragraphs, figures inline, Table I as a table.
"""

from __future__ import annotations

import argparse
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync"]  # fmt: skip


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_lab(port: int, token: str) -> subprocess.Popen:
    """JupyterLab on 127.0.0.1:port, serving this repository; returns once it answers."""
    lab = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1",
         f"--port={port}", f"--IdentityProvider.token={token}",
         f"--ServerApp.root_dir={ROOT}", "--ServerApp.port_retries=0",
         *(["--allow-root"] if os.geteuid() == 0 else [])],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if lab.poll() is not None:
            raise RuntimeError(f"JupyterLab exited: {lab.stderr.read().decode()[-2000:]}")
        try:
            url = f"http://127.0.0.1:{port}/api/status?token={token}"
            with urllib.request.urlopen(url, timeout=2):
                return lab
        except OSError:
            time.sleep(0.5)
    stop(lab)
    raise RuntimeError(f"JupyterLab did not answer on 127.0.0.1:{port} within 90 s")


def stop(process: subprocess.Popen) -> None:
    """Stop the process we started (its session, by PID), and nothing else."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def shoot(port: int, token: str, notebooks: list[Path], out: Path, chromium: str,
          screens: int, width: int, height: int) -> list[Path]:
    from playwright.sync_api import sync_playwright

    written = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": width, "height": height})
        for nb in notebooks:
            rel = nb.relative_to(ROOT).as_posix()
            page.goto(f"http://127.0.0.1:{port}/lab/tree/{rel}?token={token}&reset")
            page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=60_000)
            page.wait_for_timeout(3000)  # outputs and MathJax settle
            no = page.get_by_role("button", name="No", exact=True)
            if no.count():  # "notified about official Jupyter news?": not in the pictures
                no.first.click()
                page.wait_for_timeout(500)
            scroller = page.locator(".jp-WindowedPanel-outer").first
            for k in range(screens):
                path = out / f"{nb.stem}-{k}.png"
                page.screenshot(path=str(path))
                written.append(path)
                before = scroller.evaluate("el => el.scrollTop")
                scroller.evaluate("el => el.scrollBy(0, el.clientHeight * 0.9)")
                page.wait_for_timeout(1200)
                if scroller.evaluate("el => el.scrollTop") == before:
                    break  # the end of the notebook
        browser.close()
    return written


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--notebooks", nargs="*", default=None,
                        help="executed notebooks (default: results/notebooks/*.ipynb)")
    parser.add_argument("--out", default="results/screenshots")
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    parser.add_argument("--screens", type=int, default=12, help="at most this many per notebook")
    parser.add_argument("--size", default="1400x1000", help="viewport WIDTHxHEIGHT in px")
    args = parser.parse_args()
    if not Path(args.chromium).exists():
        parser.error(f"no Chromium at {args.chromium}: `apt-get install chromium` or --chromium")
    width, height = (int(v) for v in args.size.split("x"))
    notebooks = ([Path(p).resolve() for p in args.notebooks] if args.notebooks
                 else sorted((ROOT / "results" / "notebooks").glob("*.ipynb")))  # fmt: skip
    missing = [str(p) for p in notebooks if not p.exists()]
    if not notebooks or missing:
        parser.error(f"no executed notebooks to open (missing: {missing}); run `make reproduce`")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    port, token = free_port(), secrets.token_hex(16)
    lab = start_lab(port, token)
    try:
        written = shoot(port, token, notebooks, out, args.chromium, args.screens, width, height)
    finally:
        stop(lab)
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
