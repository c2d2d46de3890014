"""Fixtures for the viewer tests: the shipped champions, a small run directory, a headless browser."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

from mav.shared.individual import load_individual, save_individual

SAVED = Path(__file__).resolve().parents[2] / "saved_individuals"


@pytest.fixture(scope="session")
def static_file() -> Path:
    return SAVED / "static_arch5.json"


@pytest.fixture(scope="session")
def team_file() -> Path:
    return SAVED / "team_arch1.json"


@pytest.fixture(scope="session")
def evasive_file() -> Path:
    return SAVED / "evasive_third_arch5.json"


@pytest.fixture(scope="session")
def city_file() -> Path:
    return SAVED / "city_arch5.json"


@pytest.fixture()
def run_dir(tmp_path: Path, static_file: Path) -> Path:
    """A run directory as `mav evolve` leaves it (champion.json, bests/gen_NNNNNN.json): the shipped
    champion as generation 40 and champion, a perturbed copy as generation 0."""
    ind = load_individual(static_file)
    run = tmp_path / "run"
    (run / "bests").mkdir(parents=True)
    save_individual(ind.model_copy(update={"generation": 40}), run / "champion.json")
    save_individual(ind.model_copy(update={"generation": 40}), run / "bests" / "gen_000040.json")
    early = ind.model_copy(update={"generation": 0, "genome": [g * 0.5 for g in ind.genome]})
    save_individual(early, run / "bests" / "gen_000000.json")
    return run


@pytest.fixture()
def bad_files(tmp_path: Path, static_file: Path) -> dict[str, Path]:
    """Broken individual files, by what is wrong with them."""
    doc = json.loads(static_file.read_text())
    out = {}
    out["malformed"] = tmp_path / "malformed.json"
    out["malformed"].write_text('{"format": "mav-individual", "version": 1, "genome": [1, 2,')
    wrong_version = dict(doc, version=7)
    out["version"] = tmp_path / "version.json"
    out["version"].write_text(json.dumps(wrong_version))
    short = dict(doc, genome=doc["genome"][:-3])
    out["genome"] = tmp_path / "genome.json"
    out["genome"].write_text(json.dumps(short))
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=800,600"]


REQUIRE_BROWSER = "MAV_REQUIRE_BROWSER"
"""Set to 1 (CI's .ci/run does) and a missing chromium fails the browser tests instead of skipping them."""


def find_chromium() -> str:
    """The chromium executable. Without one the browser tests skip with the reason, unless
    MAV_REQUIRE_BROWSER=1 asks for them (then it is a failure)."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is not None:
        return exe
    why = "chromium is not installed (apt-get install -y chromium; .ci/run installs it)"
    if os.environ.get(REQUIRE_BROWSER) == "1":
        pytest.fail(f"{why}, and {REQUIRE_BROWSER}=1 requires the browser tests")
    pytest.skip(f"{why}: the headless-browser tests skip; set {REQUIRE_BROWSER}=1 to make this a failure")


@pytest.fixture()
def chromium():
    """Start headless Chromium on a URL: ``open(url, *extra_flags)``; killed at teardown. Without
    chromium the test skips (fails under MAV_REQUIRE_BROWSER=1): see ``find_chromium``."""
    procs, dirs = [], []
    exe = find_chromium()

    def open_url(url: str, *extra_flags: str) -> subprocess.Popen:
        d = tempfile.mkdtemp(prefix="mav-chromium-")
        dirs.append(d)
        p = subprocess.Popen([exe, *CHROMIUM_FLAGS, *extra_flags, f"--user-data-dir={d}", url],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(p)
        return p

    yield open_url
    for p in procs:
        p.kill()
        p.wait(timeout=10)
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


def devtools_page_ws(port: int, deadline: float) -> str:
    """The DevTools websocket address of the first page of a chromium started with
    ``--remote-debugging-port=port``."""
    import json
    import time
    import urllib.request

    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            if pages:
                return pages[0]["webSocketDebuggerUrl"]
        except OSError:
            pass
        time.sleep(0.2)
    raise AssertionError("chromium's DevTools endpoint did not come up")


class DevTools:
    """The DevTools protocol on one page: ``await call(method, **params)``, ``await value(js)``
    (a JS expression returning a JSON string, decoded), ``await screenshot()`` (RGB array)."""

    def __init__(self, ws) -> None:
        self.ws, self.n = ws, 0

    async def call(self, method: str, **params) -> dict:
        import json

        self.n += 1
        await self.ws.send(json.dumps({"id": self.n, "method": method, "params": params}))
        while True:
            msg = json.loads(await self.ws.recv())
            if msg.get("id") == self.n:
                return msg.get("result", {})

    async def value(self, expr: str):
        import json

        r = await self.call("Runtime.evaluate", expression=expr, returnByValue=True)
        v = r.get("result", {}).get("value")
        return None if v is None else json.loads(v)

    async def screenshot(self):
        import base64
        import io

        import numpy as np
        from PIL import Image

        shot = await self.call("Page.captureScreenshot", format="png")
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB"))


def run_devtools(port: int, body, *, timeout_s: float = 90.0):
    """Connect to the page of the chromium on DevTools ``port`` and run ``await body(DevTools)``."""
    import asyncio
    import time

    import websockets

    async def main():
        url = devtools_page_ws(port, time.monotonic() + timeout_s)
        async with websockets.connect(url, max_size=2**28) as ws:
            return await asyncio.wait_for(body(DevTools(ws)), timeout_s)

    return asyncio.run(main())
