"""numba's cache of the kernel is invalidated by an edit of any file of the kernel package."""

from __future__ import annotations

import shutil

from mav.shared import kernel as K
from mav.shared.kernel import cache


def test_every_cached_kernel_function_carries_the_package_stamp():
    """An entry point compiles step.py's code into itself: its cache must know step.py's content."""
    from mav.shared.kernel import batch

    for f in (batch.lanes_entry(True, 0, 0), batch.lanes_entry(False, 3, 0), batch.worker_single, batch.worker_team,
              K.run_single_episode, K.run_team_episode, K.score, K.sense, K.rotate):
        locator = f._cache._impl.locator
        assert isinstance(locator, cache.PackageCacheLocator), f
        assert locator.get_source_stamp()[1] == cache.package_stamp()


def test_the_package_stamp_changes_with_any_file(tmp_path):
    for path in cache.HERE.glob("*.py"):
        shutil.copy(path, tmp_path / path.name)
    before = cache.package_stamp(tmp_path)
    assert before == cache.package_stamp()
    step = tmp_path / "step.py"
    step.write_text(step.read_text() + "\n# an edit\n")
    assert cache.package_stamp(tmp_path) != before
