"""A file name that is HTML, opened in the live viewer in a real browser, shows as text: no element
from the name reaches the page (viser renders Markdown's raw HTML unsanitised)."""

from __future__ import annotations

import asyncio
import contextlib
import io
import threading

import pytest
import viser

from mav.viewer.app import ViewerApp
from mav.viewer.replay import open_source
from tests.viewer.conftest import free_port, run_devtools

NAME = '<img src=x onerror="document.body.dataset.pwned=1">'

_PROBE = ("JSON.stringify([document.querySelectorAll('img[src=\"x\"]').length, "
          "document.body.dataset.pwned || null, document.body.innerText.includes('<img src=x')])")


async def _probe(page) -> list | None:
    """Poll the page until the title is rendered; the last probe's values."""
    last = None
    for _ in range(120):
        last = await page.value(_PROBE)  # None while the page has no body yet
        if last is not None and last[2]:  # the title has been rendered
            return last
        await asyncio.sleep(0.5)
    return last


@pytest.mark.slow
def test_a_hostile_file_name_shows_as_text_in_the_browser(chromium, static_file, tmp_path):
    hostile = tmp_path / f"{NAME}.json"
    hostile.write_bytes(static_file.read_bytes())
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        ViewerApp(server, open_source(hostile), epochs=1)
        connected = threading.Event()
        server.on_client_connect(lambda c: connected.set())
        port = free_port()
        chromium(f"http://127.0.0.1:{server.get_port()}", f"--remote-debugging-port={port}")
        images, pwned, shown = run_devtools(port, _probe, timeout_s=60)
        assert connected.wait(60)
        assert shown, "the file name never appeared as text"
        assert images == 0 and pwned is None
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
