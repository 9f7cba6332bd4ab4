"""`dart-drake run --record FILE.html`: a self-contained Meshcat replay of the episode."""

import base64
import json
import re

from dart_drake.cli import main


def test_record_writes_a_self_contained_meshcat_replay(tmp_path):
    html = tmp_path / "replays" / "episode.html"
    summary_file = tmp_path / "run.json"
    rc = main(["run", "--station", "gimbal", "--duration", "0.5", "--out", str(tmp_path / "out"),
               "--record", str(html), "--json", str(summary_file)])
    summary = json.loads(summary_file.read_text())
    assert rc == 0 and summary["status"] == "ok", summary
    assert summary["record"] == str(html)
    text = html.read_text()
    assert text.lstrip().startswith("<!DOCTYPE html>")
    # Meshcat's viewer is inlined (no script fetched from elsewhere) ...
    assert "meshcat" in text.lower()
    assert not re.search(r"<script[^>]*\bsrc=", text)
    # ... and so is the recorded scene, as base64 msgpack commands the page decodes: the
    # tray's and the object's geometry and an animation of the episode.
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", text)
    commands = b"".join(base64.b64decode(blob) for blob in blobs)
    assert b"/drake/visualizer/tray" in commands
    assert b"/drake/visualizer/object" in commands
    assert b"set_animation" in commands
