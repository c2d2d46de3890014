"""The README's test command passes on a machine without a browser: the browser tests skip with a
reason there, and fail only where MAV_REQUIRE_BROWSER=1 asks for them (CI)."""

from __future__ import annotations

import shutil

import pytest

from tests.viewer import conftest


def test_without_chromium_the_browser_tests_skip_with_the_reason(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.delenv("MAV_REQUIRE_BROWSER", raising=False)
    with pytest.raises(pytest.skip.Exception, match="chromium is not installed"):
        conftest.find_chromium()


def test_without_chromium_and_with_mav_require_browser_they_fail(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setenv("MAV_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception, match="MAV_REQUIRE_BROWSER=1 requires"):
        conftest.find_chromium()


def test_with_chromium_the_executable_is_found(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/chromium" if name == "chromium" else None)
    assert conftest.find_chromium() == "/usr/bin/chromium"


def test_ci_requires_the_browser():
    from pathlib import Path

    ci = (Path(__file__).resolve().parents[2] / ".ci" / "run").read_text()
    assert "export MAV_REQUIRE_BROWSER=1" in ci
