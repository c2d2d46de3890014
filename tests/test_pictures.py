"""The README's pictures: mav's own, small, in the README, and remade by the documented command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PICTURES = ("flight", "city", "report")
MAX_KB = 250


def test_the_readme_opens_with_small_pictures_and_says_how_to_remake_them():
    readme = (ROOT / "README.md").read_text()
    first_section = readme.index("\n## ")
    for name in PICTURES:
        path = ROOT / "docs" / "img" / f"{name}.png"
        assert path.stat().st_size < MAX_KB * 1024, f"{path.name}: {path.stat().st_size / 1024:.0f} KiB"
        ref = readme.index(f"(docs/img/{name}.png)")
        assert ref < first_section  # before the set-up: what mav does, before it is installed
    assert "`python3 docs/make_pictures.py`" in readme


@pytest.mark.slow
def test_make_pictures_makes_the_viewer_picture(tmp_path):
    """The viewer picture (headless chromium, about 15 s): a real screenshot, not a blank page."""
    from PIL import Image

    from tests.viewer.conftest import find_chromium

    find_chromium()  # skips without chromium (fails under MAV_REQUIRE_BROWSER=1)
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_pictures.py"), "--only", "flight",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    path = tmp_path / "flight.png"
    assert "flight.png" in r.stdout and path.stat().st_size < MAX_KB * 1024
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[1] == 1200
    left, panel = img[:, : img.shape[1] * 2 // 3], img[:, img.shape[1] * 3 // 4 :]
    assert left.std() > 10 and panel.std() > 10  # a scene and a panel with text, not a blank page
    colourful = (left.max(axis=-1).astype(int) - left.min(axis=-1)) > 60
    assert colourful.mean() > 0.002  # the path, the aircraft, the target


def test_make_pictures_refuses_an_unknown_picture():
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_pictures.py"), "--only", "fligth"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert r.stderr.strip().splitlines()[-1] == "make_pictures: unknown picture(s) fligth; choose from flight, city, report"
