"""`mav record`: the .rrd file reads back with Rerun's own reader, with the expected content."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
import rerun as rr

from mav.shared.individual import load_individual
from mav.viewer.replay import Replay, choose_starts
from mav.viewer.rrd import quat_xyzw, write_rrd


def _column(store_stream, entity: str, component: str) -> np.ndarray:
    """All values of one temporal component of one entity, in row order (steps ascending)."""
    rows, steps = [], []
    for chunk in store_stream:
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        steps.extend(rb.column("step").to_pylist())
        col = rb.column(component)
        rows.extend(col.to_pylist())
    order = np.argsort(steps)
    return np.asarray([rows[i] for i in order], dtype=object), np.asarray(steps)[order]


@pytest.fixture(scope="module")
def team_recording(tmp_path_factory, team_file):
    ind = load_individual(team_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=2))
    path = tmp_path_factory.mktemp("rrd") / "team.rrd"
    write_rrd(replay, path)
    return replay, path


def test_rrd_has_one_entity_per_mav_with_every_step(team_recording):
    replay, path = team_recording
    reader = rr.chunk.RrdReader(path)
    assert [r.application_id for r in reader.recordings()] == ["mav_replay"]
    chunks = list(reader.stream())
    entities = {c.entity_path for c in chunks}
    M = replay.experiment.scenario.team_size
    for ep in replay.epochs:
        root = f"/epoch_{ep.index + 1}"
        expected = {f"{root}/target", f"{root}/starts", f"{root}/summary"}
        for m in range(1, M + 1):
            expected |= {f"{root}/mav_{m}", f"{root}/path_{m}", f"{root}/distance/mav_{m}"}
            expected |= {f"{root}/inputs/mav_{m}/{n}" for n in replay.input_names}
            expected |= {f"{root}/outputs/mav_{m}/{n}" for n in replay.output_names}
        assert expected <= entities, expected - entities
        # every step of every MAV: translation and quaternion rows 0..length on the step timeline
        for m in range(M):
            trans, steps = _column(chunks, f"{root}/mav_{m + 1}", "Transform3D:translation")
            np.testing.assert_array_equal(steps, np.arange(ep.n_steps))
            np.testing.assert_allclose(np.stack(trans).astype(float).reshape(-1, 3), ep.pos_world[m], rtol=1e-6)
            quat, _ = _column(chunks, f"{root}/mav_{m + 1}", "Transform3D:quaternion")
            np.testing.assert_allclose(np.stack(quat).astype(float).reshape(-1, 4), quat_xyzw(ep.quat_wxyz[m]), atol=1e-6)
            dist, steps = _column(chunks, f"{root}/distance/mav_{m + 1}", "Scalars:scalars")
            assert len(steps) == ep.n_steps
            np.testing.assert_allclose(np.concatenate(dist).astype(float), ep.dist_gu[m], rtol=1e-6)
        _, steps = _column(chunks, f"{root}/target", "Points3D:positions")
        assert len(steps) == ep.n_steps
    assert "/world/box" in entities and "/" in entities
    # a blueprint with one tab per epoch comes with the recording
    assert len(reader.blueprints()) == 1


def test_rerun_quaternions_are_xyzw():
    """The one conversion: (w, x, y, z) -> (x, y, z, w)."""
    np.testing.assert_array_equal(quat_xyzw(np.array([[1.0, 2, 3, 4]])), [[2.0, 3, 4, 1]])


def test_rerun_cli_reads_the_recording(team_recording, tmp_path):
    """`rerun rrd stats` (Rerun's own CLI) accepts the file; HOME isolated (it writes settings there)."""
    _, path = team_recording
    exe = shutil.which("rerun")
    assert exe is not None, "the rerun CLI ships with rerun-sdk"
    env = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path / ".config"),
               XDG_DATA_HOME=str(tmp_path / ".local"))
    p = subprocess.run([exe, "rrd", "stats", str(path)], env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "rows" in (p.stdout + p.stderr).lower()


def test_garbage_rrd_is_rejected_by_the_reader(tmp_path):
    """Sanity of the check above: the reader really parses (a garbage file raises)."""
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not an rrd file at all" * 10)
    with pytest.raises(Exception):  # noqa: B017 - any error from the reader will do
        list(rr.chunk.RrdReader(bad).stream())


def test_write_is_atomic_and_leaves_no_temporary(team_recording, tmp_path):
    replay, _ = team_recording
    out = tmp_path / "flight.rrd"
    write_rrd(replay, out)
    assert out.stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["flight.rrd"]


