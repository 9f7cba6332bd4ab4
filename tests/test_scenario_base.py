"""Scenario files layered on a base (``base:``) and the unknown_friction preset."""

import pytest

from dart_drake.scenario import ConfigError, DumpScenario, LoadScenario


def test_unknown_friction_is_default_with_the_models_friction_fixed():
    a, b = LoadScenario("unknown_friction"), LoadScenario("default")
    assert a.model.friction == 0.1 and b.model.friction is None
    b.model.friction = 0.1
    assert DumpScenario(a) == DumpScenario(b)


def test_relative_base_overrides_and_round_trips(tmp_path):
    (tmp_path / "parent.yaml").write_text("base: default\nduration: 3.0\nobject:\n  mass: 2.0\n")
    (tmp_path / "child.yaml").write_text("base: parent.yaml\nobject:\n  friction: 0.2\n")
    s = LoadScenario(tmp_path / "child.yaml")
    assert (s.duration, s.object.mass, s.object.friction) == (3.0, 2.0, 0.2)
    assert s.ppo_adapter.adapted == LoadScenario("default").ppo_adapter.adapted
    assert s.base == ""
    assert DumpScenario(LoadScenario(data=DumpScenario(s))) == DumpScenario(s)


def test_base_cycles_and_missing_bases_are_errors(tmp_path):
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ConfigError, match="cycle"):
        LoadScenario(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("base: nowhere.yaml\n")
    with pytest.raises(ConfigError, match="nowhere.yaml"):
        LoadScenario(tmp_path / "c.yaml")


def test_a_dump_names_the_fields_added_since_it_was_written(tmp_path, capsys):
    """A complete dump (``base: ""``) without a field takes today's default for it: the
    fields are listed with their values; a partial file or a fresh dump lists none, and
    `dart-drake run` says so in one line on stderr."""
    from dart_drake import cli
    from dart_drake.scenario import DumpMissingFields
    dump = DumpScenario(LoadScenario("default"))
    fresh = tmp_path / "fresh.yaml"
    fresh.write_text(dump)
    assert DumpMissingFields(fresh) == []
    old = tmp_path / "old.yaml"
    old.write_text(dump.replace("  floor_release_time: 0.1\n", "")
                   .replace("  breakaway_retry_lost: true\n", ""))
    assert old.read_text() != dump
    assert DumpMissingFields(old) == [("mpc.breakaway_retry_lost", True),
                                      ("friction_rls.floor_release_time", 0.1)]
    partial = tmp_path / "partial.yaml"
    partial.write_text("object: {mass: 2.0}\n")  # starts from the default preset
    assert DumpMissingFields(partial) == [] and DumpMissingFields("default") == []
    assert cli.main(["run", "--scenario", str(old), "--duration", "0.01",
                     "--out", str(tmp_path / "run")]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines()
             if line.startswith("note:")]
    assert notes == [f"note: {old} is a scenario dump without 2 field(s) added since it was "
                     "written; they take today's defaults: mpc.breakaway_retry_lost=True, "
                     "friction_rls.floor_release_time=0.1 (give --scenario-text to set them)"]
