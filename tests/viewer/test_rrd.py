"""`mav record`: the .rrd file reads back with Rerun's own reader, with the expected content."""

from __future__ import annotations

import os
import re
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
        _, steps = _column(chunks, f"{root}/target", "Transform3D:translation")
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



def _static(chunks, entity: str) -> dict:
    for c in chunks:
        if c.entity_path == entity and c.is_static:
            rb = c.to_record_batch()
            return {n: rb.column(n).to_pylist()[0] for n in rb.schema.names}
    raise AssertionError(f"no static data for {entity}")


def test_inputs_and_outputs_have_distinct_named_colours(team_recording):
    """Yaw and end (and every other pair of series in one chart) come out in different colours."""
    replay, path = team_recording
    chunks = list(rr.chunk.RrdReader(path).stream())
    for group, names in (("inputs", replay.input_names), ("outputs", replay.output_names)):
        colors = []
        for name in names:
            props = _static(chunks, f"/epoch_1/{group}/mav_1/{name}")
            assert props["SeriesLines:names"] == [name]
            colors.append(props["SeriesLines:colors"][0])
        assert len(set(colors)) == len(names), (group, colors)


def test_paths_grow_with_the_step_instead_of_showing_the_future(team_recording):
    """A path is one segment per step on the step timeline (the 3D view shows start..cursor), with
    no static strip that would show the whole future path at step 0."""
    replay, path = team_recording
    chunks = list(rr.chunk.RrdReader(path).stream())
    ep = replay.epochs[0]
    strips, steps = _column(chunks, "/epoch_1/path_1", "LineStrips3D:strips")
    last = int(min(ep.end_step[0], ep.length))
    np.testing.assert_array_equal(steps, np.arange(last + 1))
    seg = np.asarray(strips[10], dtype=object)
    np.testing.assert_allclose(np.stack(seg).astype(float).reshape(2, 3), ep.pos_world[0, 9:11], rtol=1e-5)
    static = [c for c in chunks if c.entity_path == "/epoch_1/path_1" and c.is_static]
    assert all("LineStrips3D:strips" not in c.to_record_batch().schema.names for c in static)


def test_run_metadata_are_recording_properties(team_recording):
    replay, path = team_recording
    props = _static(list(rr.chunk.RrdReader(path).stream()), "/__properties/run")
    ind = replay.individual
    assert props["seed"] == [ind.experiment.seed] and props["generation"] == [ind.generation]
    assert props["architecture"] == [ind.experiment.architecture.describe()]
    assert props["fitness"] == [pytest.approx(ind.fitness)]
    assert props["scenario"] == ["team"]
    import json

    assert json.loads(props["config"][0])["scenario"]["team_size"] == 4


def test_every_recording_gets_a_fresh_id(team_recording, tmp_path):
    replay, path = team_recording
    again = write_rrd(replay, tmp_path / "again.rrd")
    ids = [r.recording_id for p in (path, again) for r in rr.chunk.RrdReader(p).recordings()]
    assert len(ids) == 2 and ids[0] != ids[1]


def _rerun(args: list[str], home) -> str:
    """Rerun's own CLI on a file (HOME isolated: it writes settings there on first use)."""
    exe = shutil.which("rerun")
    assert exe is not None, "the rerun CLI ships with rerun-sdk"
    env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"), XDG_DATA_HOME=str(home / ".local"))
    p = subprocess.run([exe, *args], env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_the_blueprint_is_the_active_one_so_rerun_opens_on_the_epoch_tabs(team_recording, tmp_path):
    """The file activates mav's blueprint (and makes it the default): Rerun's viewer shows the tabs
    "epoch 1..N" instead of its own heuristic layout. Read back from the file with `rerun rrd print`,
    Rerun's decoder (the Python reader lists the blueprint store but not its activation)."""
    replay, path = team_recording
    [bp] = rr.chunk.RrdReader(path).blueprints()
    commands = re.findall(r"BlueprintActivationCommand\(StoreId\(Blueprint, \"([^\"]+)\", \"([^\"]+)\"\), "
                          r"make_active: (\w+), make_default: (\w+)\)", _rerun(["rrd", "print", str(path)], tmp_path))
    assert commands == [(bp.application_id, bp.recording_id, "true", "true")], commands
    tabs = [_static_blueprint(path, e)["ContainerBlueprint:display_name"][0]
            for e in _blueprint_entities(path, "ContainerBlueprint:display_name")]
    assert sorted(tabs) == [f"epoch {ep.index + 1}" for ep in replay.epochs]


def _blueprint_entities(path, component: str) -> list[str]:
    reader = rr.chunk.RrdReader(path)
    [bp] = reader.blueprints()
    return sorted({c.entity_path for c in reader.stream(store=bp)
                   if component in c.to_record_batch().schema.names})


def _static_blueprint(path, entity: str) -> dict:
    """The blueprint components of one entity of the blueprint store, by name: the row's values
    (a list: one value for most components, every query of a view's contents)."""
    reader = rr.chunk.RrdReader(path)
    [bp] = reader.blueprints()
    out = {}
    for c in reader.stream(store=bp):
        if c.entity_path == entity:
            rb = c.to_record_batch()
            out.update({n: rb.column(n).to_pylist()[0] for n in rb.schema.names if ":" in n})
    return out


def _flight_eyes(path) -> dict[int, dict]:
    """Epoch index -> the EyeControls3D of that epoch's 3D "flight" view, from the blueprint store."""
    eyes = {}
    for entity in _blueprint_entities(path, "EyeControls3D:position"):
        view = entity.rsplit("/", 1)[0]
        assert _static_blueprint(path, view)["ViewBlueprint:display_name"] == ["flight"]
        query = _static_blueprint(path, f"{view}/ViewContents")["ViewContents:query"]
        [epoch] = {int(m) for q in query for m in re.findall(r"/epoch_(\d+)/", q)}
        eyes[epoch - 1] = {k: v[0] for k, v in _static_blueprint(path, entity).items()}
    return eyes


def test_each_3d_view_starts_at_its_epochs_overview_not_at_the_whole_box(static_file, tmp_path):
    """The eye of each epoch's 3D view is the live viewer's overview of that epoch, framed for Rerun's
    55-degree field of view in a square view (``mav.viewer.camera``): the whole flight and its target
    are in the view, they fill a good part of it, and the eye is far closer than one that frames the
    whole box; Y up."""
    from mav.viewer.camera import overview_camera, project
    from mav.viewer.rrd import RERUN_FOV_RAD, RERUN_VIEW
    from mav.viewer.scene import SCENE_PER_GU

    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=4))
    path = write_rrd(replay, tmp_path / "static.rrd")
    eyes = _flight_eyes(path)
    assert sorted(eyes) == [0, 1, 2, 3]
    sc = ind.experiment.scenario
    box_pos, box_look = overview_camera(sc, window=RERUN_VIEW, fov_rad=RERUN_FOV_RAD)
    box_distance = np.linalg.norm(box_pos - box_look) / SCENE_PER_GU
    for ep in replay.epochs:
        eye = eyes[ep.index]
        pos, look = np.array(eye["EyeControls3D:position"]), np.array(eye["EyeControls3D:look_target"])
        assert eye["EyeControls3D:eye_up"] == [0.0, 1.0, 0.0]
        assert np.linalg.norm(pos - look) < 0.6 * box_distance
        pts = np.concatenate([ep.pos_world.reshape(-1, 3), ep.target_pos_world])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        ndc = project(pts, pos * SCENE_PER_GU, look * SCENE_PER_GU, aspect=1.0, fov_rad=RERUN_FOV_RAD)
        assert np.abs(ndc).max() <= 1.0, (ep.index, np.abs(ndc).max())  # in the view
        assert np.abs(ndc).max() >= 0.5, (ep.index, np.abs(ndc).max())  # and not a speck in it
