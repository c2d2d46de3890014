"""`mav view` and `mav record` on the command line: outputs written, user errors as one line."""

from __future__ import annotations

import re

import pytest
import rerun as rr
from typer.testing import CliRunner

from mav.cli import app

runner = CliRunner()

MESSAGES = {
    "malformed": "not valid JSON",
    "version": "version 7 is not supported",
    "genome": "genome has",
}


@pytest.mark.parametrize("problem", sorted(MESSAGES))
@pytest.mark.parametrize("command", ["view", "record"])
def test_bad_files_give_one_line_and_non_zero_exit(command, problem, bad_files, tmp_path):
    path = bad_files[problem]
    args = [command, str(path), "--no-browser"] if command == "view" else [command, str(path), "-o",
                                                                          str(tmp_path / "x.rrd")]
    result = runner.invoke(app, args)
    assert result.exit_code != 0
    out = result.output
    assert "Traceback" not in out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1, out
    assert MESSAGES[problem] in lines[0] and str(path.name) in lines[0]
    assert not (tmp_path / "x.rrd").exists()


def test_wrong_genome_length_names_both_lengths(bad_files):
    result = runner.invoke(app, ["view", str(bad_files["genome"]), "--html", "out.html"])
    assert result.exit_code != 0
    assert re.search(r"genome has \d+ genes, .* needs \d+", result.output), result.output


def test_missing_file_and_unknown_generation(tmp_path, run_dir):
    result = runner.invoke(app, ["record", str(tmp_path / "nope.json"), "-o", str(tmp_path / "x.rrd")])
    assert result.exit_code != 0 and "no such file" in result.output and "Traceback" not in result.output
    result = runner.invoke(app, ["view", str(run_dir), "--generation", "7", "--html", str(tmp_path / "x.html")])
    assert result.exit_code != 0 and "no saved generation 7 (saved: 0, 40)" in result.output


def test_record_writes_a_readable_rrd(static_file, tmp_path):
    out = tmp_path / "flight.rrd"
    result = runner.invoke(app, ["record", str(static_file), "-o", str(out), "--epochs", "2"])
    assert result.exit_code == 0, result.output
    assert "2 epochs" in result.output
    entities = {c.entity_path for c in rr.chunk.RrdReader(out).stream()}
    assert {"/epoch_1/mav_1", "/epoch_2/mav_1", "/epoch_1/target"} <= entities
    assert "/epoch_3/mav_1" not in entities


def test_view_html_writes_one_self_contained_file(run_dir, tmp_path):
    out = tmp_path / "replay.html"
    result = runner.invoke(app, ["view", str(run_dir), "--generation", "0", "--html", str(out), "--epochs", "1"])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert text.startswith("<!") or text.lstrip().lower().startswith("<!doctype")
    assert "__VISER_EMBED_DATA__" in text
    # no server needed: nothing is fetched from the network or from relative paths
    assert not re.search(r"""(src|href)=["']https?://""", text)
    assert [p.name for p in tmp_path.iterdir()] == ["replay.html", "run"]


def test_record_spawn_without_a_viewer_is_a_clear_error(static_file, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no `rerun` on PATH
    out = tmp_path / "f.rrd"
    result = runner.invoke(app, ["record", str(static_file), "-o", str(out), "--epochs", "1", "--spawn"])
    assert result.exit_code != 0
    assert "no Rerun viewer found" in result.output and "Traceback" not in result.output
    assert out.exists()  # the recording itself was written


@pytest.mark.parametrize("command", ["view", "record"])
def test_unwritable_outputs_are_one_line_errors(command, static_file, tmp_path):
    for target, message in ((tmp_path / "missing" / "out.x", "does not exist"), (tmp_path, "is a directory")):
        opt = ["--html", str(target)] if command == "view" else ["-o", str(target)]
        result = runner.invoke(app, [command, str(static_file), "--epochs", "1", *opt])
        assert result.exit_code != 0
        assert message in result.output and "Traceback" not in result.output
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary left behind


def test_an_address_that_cannot_be_bound_is_an_error_not_a_hang(static_file):
    """viser retries ports forever on any bind error; `mav view` checks the address first."""
    result = runner.invoke(app, ["view", str(static_file), "--no-browser", "--epochs", "1", "--host", "999.1.1.1"])
    assert result.exit_code != 0
    assert "--host 999.1.1.1" in result.output and "Traceback" not in result.output


def test_html_embeds_every_epoch_as_a_timed_recording(team_file, tmp_path):
    """The page carries viser's serialized scene: every epoch in turn, at the asked speed."""
    import base64
    import json
    import math

    import msgspec
    import zstandard

    from mav.shared.individual import load_individual
    from mav.viewer.html import FPS, MAX_FRAMES_PER_EPOCH, PAUSE_S, write_html
    from mav.viewer.replay import Replay, choose_starts

    ind = load_individual(team_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=2))
    speed = 300.0
    text = write_html(replay, tmp_path / "r.html", speed=speed).read_text()
    data = base64.b64decode(re.search(r'__VISER_EMBED_DATA__="([^"]+)"', text).group(1))
    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    doc = msgspec.msgpack.decode(inner[8 : 8 + n])
    expected = 0.0
    for ep in replay.epochs:
        stride = max(1, math.ceil(speed / FPS), math.ceil(ep.length / MAX_FRAMES_PER_EPOCH))
        frames = len(range(0, ep.length, stride)) + 1
        expected += frames * stride / speed + PAUSE_S
    assert doc["durationSeconds"] == pytest.approx(expected)
    # the HUD's table: one entry per frame, the epochs' starts on the player's clock
    hud = json.loads(re.search(r'<script type="application/json" id="mav-hud-data">(.*?)</script>', text).group(1))
    assert [e["start"] for e in hud["epochs"]][0] == 0.0
    assert len(hud["frames"]["t"]) == sum(len(range(0, ep.length, max(1, math.ceil(speed / FPS),
                                                                       math.ceil(ep.length / MAX_FRAMES_PER_EPOCH)))) + 1
                                          for ep in replay.epochs)
    last = [i for i, e in enumerate(hud["frames"]["epoch"]) if e == 1][-1]
    assert hud["frames"]["step"][last] == replay.epochs[1].length
    assert hud["epochs"][1]["start"] == hud["frames"]["t"][hud["frames"]["epoch"].index(1)]
    assert "/epoch/label" not in str(doc["messages"])  # nothing drawn over the target any more
