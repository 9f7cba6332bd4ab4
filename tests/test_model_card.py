"""The LMPC model card's comparison and rendering (dart_drake.evaluation.model_card)."""

import json
import math

import pytest

from dart_drake.evaluation.model_card import compare, render, write_model_card


def _summary(method, status="ok", ts=1.0, ess=0.002, shape="cube", mu=0.05, success=True):
    return {"method": method, "status": status, "object": shape, "mass": 1.0,
            "friction": mu, "duration": 8.0, "settling_time_s": ts if status == "ok" else None,
            "steady_state_error_m": ess if status == "ok" else None, "success": success,
            "episode_id": f"{method}-{shape}-{ts}"}


def test_dropped_episodes_count_as_unsettled_failures():
    rows = [_summary("pmpc", "dropped", success=False), _summary("pmpc", ts=2.0, ess=0.004),
            _summary("lmpc", ts=1.0, ess=0.001), _summary("lmpc", ts=3.0, ess=0.003),
            _summary("rmpc"), {"method": "pmpc", "status": "error", "object": "cube",
                               "mass": 1.0, "friction": 0.05}]
    c = compare(rows)
    p, lm = c["overall"]["pmpc"], c["overall"]["lmpc"]
    assert p["episodes"] == 2 and lm["episodes"] == 2 and "rmpc" not in c["overall"]
    assert p["settling_time_s"] == (8.0 + 2.0) / 2  # The drop counts its whole duration.
    assert p["ess_mm_median"] == math.inf and p["ess_mm_mean_ok"] == 4.0
    assert p["ok_rate"] == 0.5 and p["success_rate"] == 0.5
    assert lm["settling_time_s"] == 2.0 and lm["ess_mm_median"] == 2.0
    text = render({"config": {"seed": 0}, "timesteps": 10, "wall_time_s": 60.0,
                   "steps_per_second": 1.0}, c, "dart-drake train X", "dart-drake sweep Y",
                  {"text": "t", "verdict": "V"})
    assert "`dart-drake train X`" in text
    assert "| cube 1 kg mu 0.05 | PMPC | 2 | 5.00 | 8.00 | inf" in text
    assert text.rstrip().endswith("V")


def test_write_model_card_copies_the_policy_and_states_the_verdict(tmp_path):
    train, sweep, out = tmp_path / "train", tmp_path / "sweep", tmp_path / "out"
    (sweep / "episodes").mkdir(parents=True)
    train.mkdir()
    (train / "train.json").write_text(json.dumps(
        {"timesteps": 100, "wall_time_s": 120.0, "steps_per_second": 0.8,
         "config": {"seed": 0, "workers": 2}}))
    (train / "policy.pt").write_bytes(b"weights")
    for i, row in enumerate([_summary("pmpc", ts=2.0, ess=0.004),
                             _summary("lmpc", ts=1.0, ess=0.001)]):
        (sweep / "episodes" / f"e{i}.json").write_text(json.dumps(row))
    card = write_model_card(train, sweep, "cmd", "eval", out)
    assert (out / "lmpc_policy.pt").read_bytes() == b"weights"
    # The run's recipe ships beside the policy.
    assert (out / "lmpc_train.json").read_text() == (train / "train.json").read_text()
    assert "**Target (LMPC beats unadapted PMPC on settling time and steady-state error): met**" \
        in card.read_text()
    assert json.loads((out / "lmpc_evaluation.json").read_text())["overall"]["lmpc"]


def test_the_card_shows_what_the_adapter_did(tmp_path):
    """The final psi of each LMPC episode, min-max per configuration, for the entries that
    moved (read from the episode logs); PMPC episodes and episodes without a log are left
    out."""
    import numpy as np

    from dart_drake.dynamics.learned import PARAMETER_NAMES
    from dart_drake.evaluation.model_card import adaptation_ranges
    episodes = tmp_path / "episodes"
    episodes.mkdir()
    nominal = np.linspace(0.1, 1.0, len(PARAMETER_NAMES))
    i_x, i_y = PARAMETER_NAMES.index("mu_x"), PARAMETER_NAMES.index("mu_y")
    rows = [_summary("lmpc", ts=1.0), _summary("lmpc", ts=2.0), _summary("lmpc", ts=3.0),
            _summary("pmpc", ts=1.0)]
    for row, (mu_x, mu_y) in zip(rows, [(0.07, 0.1), (0.09, 0.1), (0.5, 0.5), (0.5, 0.5)]):
        if row["episode_id"] == "lmpc-cube-3.0":
            continue  # no log: skipped
        end = nominal.copy()
        end[i_x], end[i_y] = mu_x, mu_y
        np.savez(episodes / f"{row['episode_id']}.npz", parameters=np.stack([nominal, end]))
    ranges = adaptation_ranges(rows, episodes)
    assert ranges["names"] == ["mu_x", "mu_y"]
    got = ranges["configurations"]["cube 1 kg mu 0.05"]
    assert got["mu_x"] == [0.07, 0.09]
    assert got["mu_y"] == [0.1, 0.1]
    text = render({"config": {"seed": 0}}, compare(rows), "c", "e", {}, ranges)
    assert "| Configuration | mu_x | mu_y |" in text
    assert "| cube 1 kg mu 0.05 | 0.070-0.090 | 0.100-0.100 |" in text
    assert "What the adapter did" not in render({"config": {}}, compare(rows), "c", "e", {})
    assert "nominal model has mu" not in text  # unknown without the sweep's scenario.yaml
    text = render({"config": {}}, compare(rows), "c", "e", {},
                  dict(ranges, nominal_friction=0.1))
    assert "the nominal model has mu = 0.1)" in text


@pytest.mark.parametrize("folder", ["lmpc_v9", "lmpc_v1", "lmpc_v4"])
def test_each_shipped_card_shows_the_numbers_of_its_evaluation_file(folder):
    """Every row of a shipped card's tables, and its verdict, is what `render` makes of
    the lmpc_evaluation.json beside it (the comparison the card was written from)."""
    from dart_drake.evaluation.model_card import verdict
    from dart_drake.parser import assets_dir
    cards = assets_dir() / "policies" / folder
    comparison = json.loads((cards / "lmpc_evaluation.json").read_text())
    card = (cards / "MODEL_CARD.md").read_text()
    rows = [line for line in render({"config": {}}, comparison, "c", "e", {}).splitlines()
            if line.startswith("| ") and (" PMPC |" in line or " LMPC |" in line)]
    assert len(rows) == 2 * 18 + 2  # both methods on the 18 configurations, and overall
    for row in rows:
        assert row in card, row
    assert verdict(comparison) in card


def _heldout(method, goal, ess, t5, status="ok", shape="cube", mu=0.15, mass=1.0):
    return {"method": method, "status": status, "object": shape, "mass": mass,
            "friction": mu, "goal_index": goal, "episode_id": f"{method}-{shape}-{mu}-g{goal}",
            "steady_state_error_m": ess, "settling_time_5mm_s": t5, "final_error_m": ess,
            "steady_command_rate_rms": 0.0}


def test_heldout_evaluation_pairs_the_goals_and_counts_a_lost_object_against_its_method(
        tmp_path):
    from dart_drake.evaluation.model_card import heldout_evaluation, render_heldout
    rows = [_heldout("lmpc", 0, 0.001, 1.0), _heldout("lmpc", 1, 0.002, 1.5),
            _heldout("rmpc", 0, 0.002, 1.2), _heldout("rmpc", 1, 0.004, 1.1),
            _heldout("pmpc_nominal", 0, None, None, status="dropped"),
            _heldout("pmpc_nominal", 1, 0.003, 2.0),
            _heldout("lmpc", 0, 0.0005, 0.9, shape="sphere"),
            _heldout("rmpc", 0, 0.0006, 0.9, shape="sphere")]
    ev = heldout_evaluation(rows, tmp_path)
    cube = ev["configurations"]["cube 1 kg mu 0.15"]["versus"]
    # LMPC - RMPC: e_ss -1 and -2 mm (mean -1.5), time -0.2 and +0.4 s (mean +0.1).
    assert cube["rmpc"]["ess_mm"]["mean_difference"] == pytest.approx(-1.5)
    assert cube["rmpc"]["ess_mm"]["lower"] and not cube["rmpc"]["t5_s"]["lower"]
    assert cube["rmpc"]["t5_s"]["mean_difference"] == pytest.approx(0.1)
    low, high = cube["rmpc"]["ess_mm"]["interval"]
    assert -2.0 - 1e-9 <= low <= -1.5 <= high <= -1.0 + 1e-9
    # The nominal PMPC lost goal 0: one pair left, no interval, and its mean over both
    # goals is infinite, so LMPC's is the lower.
    nominal = cube["pmpc_nominal"]["ess_mm"]
    assert (nominal["pairs"], nominal["goals"], nominal["interval"]) == (1, 2, None)
    assert nominal["mean_difference"] == pytest.approx(2.0 - 3.0) and nominal["lower"]
    text = render_heldout({"config": {}}, ev, command="c", eval_command="e", seed=7)
    assert "| cube 1 kg mu 0.15 | -1.50 mm [" in text
    assert "(1 of 2 kept by both)" in text
    assert "the largest mean difference over their 1 configurations, 0.100 mm" in text
    assert "reaches 5 mm sooner on average in 0 of 2 configurations" in text
    # Only the cube's e_ss interval (within [-2, -1] mm) excludes zero; its time interval
    # spans -0.2..+0.4 s, and one sphere goal or one nominal pair gives no interval.
    assert ("Of the 1 cube and cylinder configurations, intervals that exclude zero (e_ss: "
            "1 favour LMPC and 0 favour RMPC; time into 5 mm: 0 favour LMPC and 0 favour "
            "RMPC)") in text
    assert "the frictions 0.15 are none of the training grid's." in text
    assert ("Issue 17's target 2 asks LMPC at least to match RMPC. No interval excludes zero "
            "in RMPC's favour: within this sample's resolution it matches; 1 of the "
            "intervals favour LMPC.") in text
    grid = [dict(r, friction=0.1) for r in rows] + [dict(r, friction=0.2) for r in rows[:2]]
    mixed = render_heldout({"config": {}}, heldout_evaluation(grid + rows, tmp_path),
                           command="c", eval_command="e", seed=7)
    assert "of the frictions 0.1 / 0.15 / 0.2, 0.1 / 0.2 are the training grid's." in mixed
    trained = render_heldout({"config": {}}, heldout_evaluation(grid, tmp_path),
                             command="c", eval_command="e", seed=7)
    assert "the frictions 0.1 / 0.2 are the training grid's (the goals are new)." in trained


def test_heldout_evaluation_reads_the_final_friction_of_the_adaptive_methods(tmp_path):
    import numpy as np

    from dart_drake.evaluation.model_card import heldout_evaluation, render_heldout
    psi = np.zeros((3, 10))
    psi[-1, 2:4] = [0.14, 0.16]  # LMPC's mu_x, mu_y: mean 0.15
    np.savez(tmp_path / "lmpc-cube-0.15-g0.npz", parameters=psi)
    physics = np.zeros((3, 6))
    physics[-1, 0] = 0.1  # RMPC's mu: 33 % low
    np.savez(tmp_path / "rmpc-cube-0.15-g0.npz", parameters=physics)
    rows = [_heldout("lmpc", 0, 0.001, 1.0), _heldout("rmpc", 0, 0.002, 1.2)]
    ev = heldout_evaluation(rows, tmp_path)
    methods = ev["configurations"]["cube 1 kg mu 0.15"]["methods"]
    assert methods["lmpc"][0]["friction_final"] == pytest.approx(0.15)
    assert methods["rmpc"][0]["friction_final"] == pytest.approx(0.1)
    text = render_heldout({"config": {}}, ev, command="c", eval_command="e", seed=7)
    assert "LMPC's ends within 25% of the true friction in 1 of 1 episodes" in text
    assert "| cube 1 kg mu 0.15 | LMPC | 0.150 | 0% |" in text
    assert "| RMPC | 0.100" not in text  # RMPC's identification is docs/rmpc.md's
    assert "identifier's estimate" not in text  # not logged in these episodes
    # Logged: the identifier's final estimate, beside the mu the plan used.
    rows = [dict(rows[0], identifier_mu_estimate=0.2), dict(rows[0], goal_index=1,
                                                           identifier_mu_estimate=0.16)]
    np.savez(tmp_path / "lmpc-cube-0.15-g1.npz", parameters=psi)
    text = render_heldout({"config": {}}, heldout_evaluation(rows, tmp_path), command="c",
                          eval_command="e", seed=7)
    assert ("On cubes the estimate ends within 25% of the true friction in 1 of 2 episodes"
            in text)
    assert "| cube 1 kg mu 0.15 | 0.200, 0.160 | 33% |" in text


def test_the_shipped_card_is_its_evaluation_file_rendered():
    """assets/policies/MODEL_CARD.md is what `render_heldout` makes of the
    lmpc_evaluation.json and lmpc_train.json beside it, and its held-out sweep is the one
    committed where the file says (the evaluation file is that sweep's)."""
    from dart_drake.evaluation.model_card import heldout_evaluation, render_heldout
    from dart_drake.evaluation.report import load_summaries
    from dart_drake.parser import assets_dir
    cards = assets_dir() / "policies"
    evaluation = json.loads((cards / "lmpc_evaluation.json").read_text())
    train = json.loads((cards / "lmpc_train.json").read_text())
    card = evaluation.pop("card")
    text = render_heldout(train, evaluation, command=card["command"],
                          eval_command=card["eval_command"], seed=card["seed"],
                          development=card["development"])
    assert (cards / "MODEL_CARD.md").read_text() == text
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    sweep = root / card.get("eval_dir", f"docs/lmpc/heldout_{card['seed']}")
    rebuilt = heldout_evaluation(load_summaries(sweep), sweep / "episodes")
    from dart_drake.files import json_safe
    assert json.loads(json.dumps(json_safe(rebuilt))) == evaluation


def test_heldout_card_command_ships_policy_recipe_and_records_the_sweep(tmp_path, capsys):
    """`python -m dart_drake.evaluation.model_card --heldout-seed ...` writes the card, the
    evaluation (recording the sweep directory as given) and ships the policy and recipe."""
    import os
    import shutil
    from pathlib import Path

    from dart_drake.evaluation.model_card import main as card_main
    from dart_drake.parser import assets_dir
    shipped = assets_dir() / "policies"
    train = tmp_path / "train"
    train.mkdir()
    shutil.copyfile(shipped / "lmpc_policy.pt", train / "policy.pt")
    shutil.copyfile(shipped / "lmpc_train.json", train / "train.json")
    root = Path(__file__).resolve().parents[1]
    sweep = Path(os.path.relpath(root / "docs" / "lmpc" / "heldout_9091"))  # as typed
    development = tmp_path / "dev.md"
    development.write_text("Chosen on the development set.\n")
    out = tmp_path / "out"
    assert card_main(["--train", str(train), "--eval", str(sweep), "--command", "train c",
                      "--eval-command", "sweep c", "--heldout-seed", "9091",
                      "--development", str(development), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out / "MODEL_CARD.md")
    assert (out / "lmpc_policy.pt").read_bytes() == (shipped / "lmpc_policy.pt").read_bytes()
    evaluation = json.loads((out / "lmpc_evaluation.json").read_text())
    assert evaluation["card"] == {"command": "train c", "eval_command": "sweep c",
                                  "seed": 9091, "development": ["Chosen on the development set."],
                                  "eval_dir": sweep.as_posix()}
    card = (out / "MODEL_CARD.md").read_text()
    assert "goal seed 9091" in card and "Chosen on the development set." in card


def test_the_card_counts_the_configurations_where_adaptation_cannot_matter(tmp_path):
    """Against PMPC_NOMINAL the card says in how many configurations both plan with the same
    friction (spheres; the nominal friction) and how many of the others LMPC wins."""
    from dart_drake.evaluation.model_card import heldout_evaluation, render_heldout
    rows = []
    for shape, mu, lmpc_ess, nominal_ess in (("cube", 0.1, 1.0, 0.5),    # nominal = true
                                             ("cube", 0.2, 1.0, 9.0),    # LMPC lower
                                             ("cylinder", 0.2, 3.0, 2.0),  # LMPC higher
                                             ("sphere", 0.2, 1.0, 1.0)):
        for method, ess in (("lmpc", lmpc_ess), ("pmpc_nominal", nominal_ess)):
            for goal in range(2):
                rows.append(dict(_heldout(method, goal, 1e-3 * (ess + 0.1 * goal), 1.0),
                                 object=shape, friction=mu, model_friction=0.1))
    ev = heldout_evaluation(rows, tmp_path)
    text = render_heldout({"config": {}}, ev, command="c", eval_command="e", seed=7)
    assert ("In 2 of these 4 the two plan with the same friction (the spheres, and the "
            "configurations whose friction is the nominal model's), so at most 2 can show "
            "what adaptation buys. Of those 2, LMPC has the lower mean e_ss in 1") in text
    # Against RMPC (which adapts too) the card does not count this.
    assert text.count("can show what adaptation buys") == 1


def test_the_card_names_the_caution_at_rest_when_the_sweep_had_it(tmp_path):
    import numpy as np

    from dart_drake.evaluation.model_card import heldout_evaluation, render_heldout
    episodes = tmp_path / "episodes"
    episodes.mkdir()
    psi = np.zeros((3, 10))
    psi[-1, 2:4] = 0.15
    np.savez(episodes / "lmpc-cube-0.15-g0.npz", parameters=psi)
    rows = [dict(_heldout("lmpc", 0, 0.001, 1.0), identifier_mu_estimate=0.15)]
    old = render_heldout({"config": {}}, heldout_evaluation(rows, episodes), command="c",
                         eval_command="e", seed=7)
    assert "standard deviations below its estimate, which is what" in old
    (tmp_path / "base_scenario.yaml").write_text(
        "friction_rls:\n  caution: 1.0\n  rest_caution: 0.0\n")
    ev = heldout_evaluation(rows, episodes)
    assert ev["rest_caution"] == 0.0
    text = render_heldout({"config": {}}, ev, command="c", eval_command="e", seed=7)
    assert ("below its estimate while the object moves, and `friction_rls.rest_caution` "
            "(here 0) below it once the object has rested after sliding, which is what") in text


def test_the_card_names_where_lmpc_does_not_match_rmpc(tmp_path):
    """Each interval that excludes zero in RMPC's favour is named with its configuration,
    metric and mean difference; spheres (the placebo) are not counted."""
    from dart_drake.evaluation.model_card import heldout_evaluation, render_heldout
    rows = []
    for goal in range(4):
        # cylinder: LMPC 0.3-0.4 s later into 5 mm on every goal, e_ss alike.
        rows += [_heldout("lmpc", goal, 0.001 + 1e-4 * (goal % 2), 1.3 + 0.05 * goal,
                          shape="cylinder"),
                 _heldout("rmpc", goal, 0.001 + 1e-4 * ((goal + 1) % 2), 1.0,
                          shape="cylinder"),
                 # sphere: LMPC later by 0.1 s on every goal: the placebo, not counted.
                 _heldout("lmpc", goal, 0.001, 1.1, shape="sphere"),
                 _heldout("rmpc", goal, 0.001, 1.0 + 0.001 * goal, shape="sphere")]
    text = render_heldout({"config": {}}, heldout_evaluation(rows, tmp_path), command="c",
                          eval_command="e", seed=7)
    assert ("Issue 17's target 2 asks LMPC at least to match RMPC. It does not everywhere: 1 "
            "intervals exclude zero in RMPC's favour, cylinder 1 kg mu 0.15 (time into 5 mm "
            "+0.38 s); 0 favour LMPC.") in text
