"""The README's pictures, made by mav itself from shipped champions: ``python3 docs/make_pictures.py``.

Writes ``docs/img/flight.png`` (the live viewer, the main job's kind of champion in mid-flight),
``docs/img/city.png`` (the business-quarter champion weaving between the towers) and
``docs/img/report.png`` (Fig. 4 of ``mav report`` on the quick static study, which it runs: about
a minute on 2 cores). The viewer pictures are screenshots of the real viewer page in headless
Chromium (Debian's ``chromium``; ``apt-get install -y chromium``), taken through the DevTools
protocol once the scene has drawn. Every picture is quantised to a palette: small files.

``--only flight,city,report`` makes some of them; ``--out DIR`` writes elsewhere.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from base64 import b64decode
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAVED = ROOT / "saved_individuals"
WINDOW = (1440, 900)
PICTURES = ("flight", "city", "report")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def small_png(png: bytes, path: Path, *, width: int = 1200, colors: int = 192) -> None:
    """``png`` scaled to ``width`` pixels and quantised to ``colors`` colours, written to ``path``."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    if img.width > width:
        img = img.resize((width, round(img.height * width / img.width)), Image.LANCZOS)
    img = img.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    img.save(tmp, optimize=True)
    tmp.replace(path)


class Browser:
    """Headless Chromium with its DevTools port: ``open(url)``, then ``screenshot()`` as PNG bytes."""

    def __init__(self) -> None:
        exe = shutil.which("chromium") or shutil.which("chromium-browser")
        if exe is None:
            sys.exit("make_pictures: chromium is not installed (apt-get install -y chromium)")
        self.port = free_port()
        self.dir = tempfile.mkdtemp(prefix="mav-pictures-")
        self.proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
             f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--remote-debugging-port={self.port}",
             f"--user-data-dir={self.dir}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.ws = None
        self._id = 0

    def _page(self):
        from websockets.sync.client import connect

        for _ in range(100):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json", timeout=2) as r:
                    pages = [p for p in json.load(r) if p.get("type") == "page"]
                if pages:
                    return connect(pages[0]["webSocketDebuggerUrl"], max_size=None)
            except OSError:
                pass
            time.sleep(0.2)
        sys.exit("make_pictures: chromium's DevTools port did not answer")

    def call(self, method: str, **params):
        if self.ws is None:
            self.ws = self._page()
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=60))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def open(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def screenshot(self, scroll_to: str | None = None) -> bytes:
        """The page as PNG bytes; ``scroll_to``: a CSS selector the control panel scrolls to first."""
        # viser's "software WebGL rendering" toast (SwiftShader) is this machine's, not the page's
        self.call("Runtime.evaluate", expression="document.querySelectorAll('.mantine-Notification-root')"
                                                   ".forEach(n => n.remove())")
        if scroll_to is not None:
            self.call("Runtime.evaluate", expression=f"document.querySelector({json.dumps(scroll_to)})"
                                                       "?.scrollIntoView({block: 'center'})")
            time.sleep(0.5)
        return b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
        self.proc.kill()
        self.proc.wait(timeout=10)
        shutil.rmtree(self.dir, ignore_errors=True)


def viewer_picture(browser: Browser, champion: Path, out: Path, *, epoch: int | None, step_share: float,
                   camera: str, scroll_to: str | None = None) -> None:
    """A screenshot of ``mav view champion`` at ``step_share`` of ``epoch`` (None: the viewer's first)."""
    import viser

    from mav.viewer.app import ViewerApp
    from mav.viewer.replay import open_source

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = ViewerApp(server, open_source(champion))
        if epoch is not None:
            app.epoch_dd.value = app.epoch_dd.options[epoch]
        connected = threading.Event()
        server.on_client_connect(lambda _c: connected.set())
        browser.open(f"http://127.0.0.1:{server.get_port()}")
        if not connected.wait(60):
            sys.exit("make_pictures: chromium did not connect to the viewer")
        time.sleep(2.0)
        app.camera_dd.value = camera
        app.step_slider.value = round(step_share * app.epoch.length)
        time.sleep(3.0)  # the scene, the charts and the camera settle
        small_png(browser.screenshot(scroll_to), out)
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def report_picture(out: Path) -> None:
    """Fig. 4 of ``mav report`` on ``studies/static-quick.toml``, run here into a temporary folder."""
    with tempfile.TemporaryDirectory(prefix="mav-pictures-") as d:
        study = Path(d) / "static-quick"
        for cmd in (["mav", "sweep", str(ROOT / "studies" / "static-quick.toml"), "--out", str(study), "--quiet"],
                    ["mav", "report", str(study)]):
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        figs = sorted((study / "report").glob("fig4*.png"))
        if not figs:
            sys.exit(f"make_pictures: mav report wrote no Fig. 4 in {study / 'report'}")
        small_png(figs[0].read_bytes(), out, width=900, colors=128)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=",".join(PICTURES), help="comma-separated: " + ", ".join(PICTURES))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    args = ap.parse_args()
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    if unknown := set(only) - set(PICTURES):
        sys.exit(f"make_pictures: unknown picture(s) {', '.join(sorted(unknown))}; choose from {', '.join(PICTURES)}")
    t0 = time.perf_counter()
    if "flight" in only or "city" in only:
        browser = Browser()
        try:
            if "flight" in only:
                viewer_picture(browser, SAVED / "static_arch5.json", args.out / "flight.png", epoch=None,
                               step_share=0.7, camera="overview", scroll_to=".uplot")
            if "city" in only:
                viewer_picture(browser, SAVED / "city_quarter_arch10.json", args.out / "city.png", epoch=None,
                               step_share=1.0, camera="overview")
        finally:
            browser.close()
    if "report" in only:
        report_picture(args.out / "report.png")
    for name in only:
        p = args.out / f"{name}.png"
        print(f"{p.relative_to(ROOT) if p.is_relative_to(ROOT) else p}: {p.stat().st_size / 1024:.0f} KiB")
    print(f"made in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
