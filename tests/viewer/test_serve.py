"""`mav view FILE --no-browser` as a user runs it: prints its address, takes the next port when
the asked one is busy, serves the page, and stops cleanly on SIGTERM."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from tests.viewer.conftest import free_port


@pytest.mark.slow
def test_busy_port_gives_the_next_one_and_sigterm_stops(static_file):
    busy = socket.socket()
    busy.bind(("127.0.0.1", free_port()))
    busy.listen(1)
    port = busy.getsockname()[1]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "mav.cli", "view", str(static_file), "--no-browser",
                          "--port", str(port), "--epochs", "1"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        lines = []
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            line = p.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "mav viewer: http://" in line:
                break
        out = "".join(lines)
        assert f"port {port} is busy" in out, out
        url = out.split("mav viewer: ", 1)[1].split()[0]
        assert url.startswith("http://127.0.0.1:") and url != f"http://127.0.0.1:{port}"
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read().lower()
        p.send_signal(signal.SIGTERM)
        rest, _ = p.communicate(timeout=30)
        assert p.returncode == 0, rest
        assert "mav viewer stopped" in rest and "Traceback" not in out + rest
    finally:
        busy.close()
        if p.poll() is None:
            p.kill()
            p.wait()
