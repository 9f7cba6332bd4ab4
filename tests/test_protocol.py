"""The paper's protocol: which method's model is given the object's parameters, the
pmpc_nominal baseline, and the record of it in every episode file and in the report."""

import json

import numpy as np
import pytest

from dart_drake.cli import main
from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.controllers import MakeMpcModel, nominal_model_config
from dart_drake.episode import model_record
from dart_drake.evaluation.report import render_table, report_methods
from dart_drake.names import METHODS
from dart_drake.scenario import ConfigError, LoadScenario


def _scenario(protocol="given", friction=0.2):
    s = LoadScenario("default")
    s.object.friction = friction
    s.model.protocol = protocol
    return s


@pytest.mark.parametrize("protocol, expected", [
    # method: the friction its model starts from (the object's is 0.2, the nominal 0.1)
    ("given", {"pmpc": 0.2, "pmpc_nominal": 0.1, "rmpc": 0.2, "lmpc": 0.2}),
    ("paper", {"pmpc": 0.2, "pmpc_nominal": 0.1, "rmpc": 0.1, "lmpc": 0.1}),
])
def test_each_method_starts_from_the_protocols_friction(protocol, expected):
    s = _scenario(protocol)
    assert set(expected) == set(METHODS)
    for method, friction in expected.items():
        assert nominal_model_config(s, method).friction == friction, method
        assert nominal_model_config(s, method).mass == s.object.mass
        assert model_record(s, method) == {"model_protocol": protocol,
                                           "model_friction": friction, "model_mass": 1.0}


def test_nominal_friction_and_scale_apply_and_explicit_friction_stays_for_given_methods():
    s = _scenario("paper")
    s.model.nominal_friction = 0.15
    s.model.friction_scale = 2.0
    s.model.friction = 0.05  # every given-parameter method's model: pmpc
    assert nominal_model_config(s, "pmpc").friction == pytest.approx(0.1)
    for method in ("pmpc_nominal", "rmpc", "lmpc"):
        assert nominal_model_config(s, method).friction == pytest.approx(0.3), method


def test_pmpc_nominal_is_pmpc_on_the_nominal_model():
    s = _scenario()
    model = MakeMpcModel(s, "pmpc_nominal")
    names = list(model.parameter_names())
    assert model.nominal_parameters()[names.index("mu")] == pytest.approx(0.1)
    assert MakeMpcModel(s, "pmpc").nominal_parameters()[names.index("mu")] == pytest.approx(0.2)
    loop = MakeClosedLoop(s, "pmpc_nominal")
    source = loop.diagram.GetSubsystemByName("nominal_parameters")
    context = source.CreateDefaultContext()
    np.testing.assert_allclose(source.get_output_port(0).Eval(context),
                               model.nominal_parameters())


@pytest.mark.parametrize("text, message", [
    ("{model: {protocol: papr}}", "model.protocol must be one of ('given', 'paper'), got 'papr'"),
    ("{model: {nominal_friction: -0.1}}", "model.nominal_friction must be >= 0, got -0.1"),
])
def test_bad_protocol_settings_name_the_field(text, message, capsys):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        LoadScenario("default", scenario_text=text)
    assert main(["scenario", "show", "--scenario-text", text]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_run_records_the_model_it_was_given(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--station", "gimbal", "--method", "rmpc", "--protocol", "paper",
                 "--friction", "0.2", "--duration", "0.3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "rmpc"
    assert (summary["model_protocol"], summary["model_friction"]) == ("paper", 0.1)
    assert summary["model_mass"] == 1.0


def test_report_adds_pmpc_nominal_only_when_the_sweep_ran_it():
    assert report_methods([{"method": "pmpc"}]) == ["pmpc", "rmpc", "lmpc"]
    assert report_methods([{"method": "lmpc"}, {"method": "pmpc_nominal"}]) == [
        "pmpc", "pmpc_nominal", "rmpc", "lmpc"]
    rows = [{"method": m, "object": "cube", "mass": 1.0, "friction": 0.2, "status": "ok",
             "goal_index": 0, "settling_time_s": 1.0, "steady_state_error_m": 0.002,
             "final_error_m": 0.002, "success": True, "control_effort": None}
            for m in ("pmpc", "pmpc_nominal")]
    md, csv_text = render_table(rows)
    assert "| PMPC | PMPC (paper) | PMPC_NOMINAL | PMPC_NOMINAL (paper) | RMPC |" in md
    assert "pmpc_nominal_steady_state_error_m_mean" in csv_text.splitlines()[0]
    assert "| PMPC_NOMINAL | 1 | 1 | 1 | 2.00 |" in md
    assert "PMPC_NOMINAL" not in render_table(rows[:1])[0]


def test_summary_of_a_log_from_before_renamed_settings_leaves_the_model_out():
    from pathlib import Path

    from dart_drake.episode import EpisodeLog, episode_summary
    episodes = Path(__file__).resolve().parent.parent / "docs" / "results" / "sweep" / "episodes"
    log = EpisodeLog.load(sorted(episodes.glob("*.npz"))[0])
    with pytest.raises(ConfigError, match="v_max_penalty"):
        LoadScenario(data=log.scenario_yaml)  # the MPC's settings were renamed since
    summary = episode_summary(log)
    assert "model_friction" not in summary and summary["method"] == log.method
