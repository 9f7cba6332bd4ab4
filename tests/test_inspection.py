"""Graphviz inspection: the station's wiring, and `dart-drake diagram`."""

import re

from dart_drake.cli import main
from dart_drake.scenario import Scenario
from dart_drake.station import MakeTrayStation


def _edges(dot):
    return {(a, b) for a, b in re.findall(r"(s\d+):\w+:e -> (s\d+):\w+:w", dot)}


def _nodes(dot):
    """Graphviz node id of each subsystem, by name."""
    return {name: node for node, name in
            re.findall(r"(s\d+) \[shape=none, border=0, label=<.*?name=(\w+)", dot, re.S)}


def test_dual_arm_station_graphviz_names_plant_scene_graph_and_qp_and_wires_them():
    diagram = MakeTrayStation(Scenario())
    dot = diagram.GetGraphvizString(max_depth=1)
    nodes = _nodes(dot)
    pairs = _edges(dot)
    plant, sg, qp = (nodes[n] for n in ("plant", "scene_graph", "impedance_qp"))
    assert (plant, sg) in pairs and (sg, plant) in pairs  # poses out, queries back
    # QP -> (torque split) -> plant and plant -> (state split, mux) -> QP.
    split, mux = nodes["torque_split"], nodes["arms_state_mux"]
    assert (qp, split) in pairs and (split, plant) in pairs
    assert (mux, qp) in pairs
    assert (plant, nodes["left_arm_state_split"]) in pairs


def test_diagram_command_writes_dot(tmp_path):
    out = tmp_path / "station.dot"
    assert main(["diagram", "--station", "dual_arm", "--method", "none", "--out",
                 str(out)]) == 0
    text = out.read_text()
    assert text.startswith("digraph") and "impedance_qp" in text
