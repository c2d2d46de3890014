"""The city in the viewers (docs/model.md §11): one batched mesh in the scene, boxes in the recording."""

from __future__ import annotations

import numpy as np
import rerun as rr

from mav.evolver.experiment_options import build_experiment
from mav.shared.individual import make_individual
from mav.viewer.replay import Replay, choose_starts
from mav.viewer.rrd import write_rrd
from mav.viewer.scene import ReplayScene, city_mesh


def _city_individual():
    exp = build_experiment({"scenario": {"world": {"city": {"file": "business_quarter"}}}, "validation_epochs": 4})
    g = np.random.default_rng(1).uniform(-1, 1, exp.genome_length)
    return make_individual(exp, g)


def test_city_mesh_is_every_building_as_a_closed_box_with_outward_faces():
    exp = _city_individual().experiment
    b = exp.scenario.world.buildings()
    verts, faces = city_mesh(exp.scenario)
    assert verts.shape == (8 * len(b), 3) and faces.shape == (12 * len(b), 3)
    k = 3  # one building: its corners span exactly its box
    v = verts[8 * k : 8 * k + 8]
    np.testing.assert_allclose(v.min(axis=0), [b[k, 0], 0.0, b[k, 1]])
    np.testing.assert_allclose(v.max(axis=0), [b[k, 0] + b[k, 2], b[k, 4], b[k, 1] + b[k, 3]])
    centre = verts.reshape(-1, 8, 3).mean(axis=1)
    tri = verts[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = ((tri.mean(axis=1) - np.repeat(centre, 12, axis=0)) * normal).sum(axis=1)
    assert (outward > 0).all()


class _Scene:
    """A stand-in for viser's scene that records what is added to it."""

    def __init__(self) -> None:
        self.meshes: dict[str, tuple] = {}

    def add_mesh_simple(self, name, vertices, faces, **kw):
        self.meshes[name] = (vertices, faces)

    def __getattr__(self, name):
        return lambda *a, **k: None


def test_the_scene_draws_the_city_as_one_mesh():
    exp = _city_individual().experiment
    scene = _Scene()
    ReplayScene(scene, exp.scenario)
    verts, faces = scene.meshes["/world/city"]
    assert len(faces) == 12 * len(exp.scenario.world.buildings())
    empty = _Scene()
    ReplayScene(empty, build_experiment({}).scenario)
    assert "/world/city" not in empty.meshes


def test_the_recording_holds_the_buildings_as_boxes(tmp_path):
    ind = _city_individual()
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=2))
    path = write_rrd(replay, tmp_path / "city.rrd")
    chunks = [c for c in rr.chunk.RrdReader(path).stream() if c.entity_path == "/world/city"]
    assert chunks and chunks[0].is_static
    half = np.stack(chunks[0].to_record_batch().column("Boxes3D:half_sizes").to_pylist()[0]).astype(float)
    b = ind.experiment.scenario.world.buildings()
    np.testing.assert_allclose(half, np.stack([b[:, 2], b[:, 4], b[:, 3]], axis=1) / 2)
    assert any(name.startswith("ray_") for name in replay.input_names)


def test_the_html_export_holds_the_city_mesh():
    """The HTML export is the scene serializer's recording: the city's mesh message is in it."""
    import contextlib
    import io

    import viser

    from mav.viewer.html import _free_port

    ind = _city_individual()
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        ReplayScene(server.scene, ind.experiment.scenario)
        ser = server.get_scene_serializer()
        meshes = [m for _, m in ser._messages if m.get("name") == "/world/city" and m["type"] == "MeshMessage"]
        assert len(meshes) == 1
        vertices = ser._binary_buffers[meshes[0]["props"]["vertices"]["__binary_index"]]
        assert memoryview(vertices).nbytes == 8 * len(ind.experiment.scenario.world.buildings()) * 3 * 4  # float32 xyz
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
