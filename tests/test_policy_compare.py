"""`compare_policies` and `dart-drake policy show|compare`: is a retrained policy the
shipped one, and how was a policy made."""

import pytest
import torch

from dart_drake.cli import main
from dart_drake.systems.policy import (
    PolicyError,
    PolicyNetwork,
    compare_policies,
    save_policy,
)

OBS_DIM, NAMES = 6, ["mu_x", "mu_y"]


def constant_policy(path, action, **metadata):
    """A policy whose action is `action` whatever the observation (zero weights)."""
    net = PolicyNetwork(OBS_DIM, len(action))
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.action_net.bias.copy_(torch.tensor(action, dtype=torch.float32))
    return save_policy(path, net, {"parameter_names": NAMES[:len(action)], **metadata})


def random_policy(path, seed=0, **metadata):
    torch.manual_seed(seed)
    return save_policy(path, PolicyNetwork(OBS_DIM, 2), {"parameter_names": NAMES, **metadata})


def test_the_same_file_is_identical_with_no_action_difference(tmp_path):
    path = random_policy(tmp_path / "a.pt")
    result = compare_policies(path, path)
    assert result["weights_identical"] is True
    assert result["max_action_difference"] == result["median_action_difference"] == 0.0
    # A copy written again from a separately built, equal network is identical too.
    assert compare_policies(path, random_policy(tmp_path / "b.pt"))["weights_identical"]


def test_constant_actions_give_their_exact_difference(tmp_path):
    a = constant_policy(tmp_path / "a.pt", [0.25, 0.0])
    b = constant_policy(tmp_path / "b.pt", [0.0, -0.5], action_scale=1.0)
    result = compare_policies(a, b, samples=7, seed=3, bound=2.0)
    assert result == {"weights_identical": False, "max_action_difference": 0.5,
                      "median_action_difference": 0.5, "samples": 7, "seed": 3, "bound": 2.0}
    # The action scale is part of the policy: 0.5 * 0.25 against 0.
    c = constant_policy(tmp_path / "c.pt", [0.25, 0.0], action_scale=0.5)
    zero = constant_policy(tmp_path / "zero.pt", [0.0, 0.0])
    assert compare_policies(c, zero)["max_action_difference"] == 0.125
    assert not compare_policies(a, c)["weights_identical"]  # same weights, other scale


def test_other_normalisation_is_another_policy(tmp_path):
    a = random_policy(tmp_path / "a.pt")
    b = random_policy(tmp_path / "b.pt", obs_mean=[0.5] * OBS_DIM, obs_std=[1.0] * OBS_DIM)
    result = compare_policies(a, b)
    assert result["weights_identical"] is False
    assert result["max_action_difference"] > result["median_action_difference"] > 0.0
    other = random_policy(tmp_path / "other.pt", seed=1)
    assert compare_policies(a, other)["max_action_difference"] > 0.0


def test_incomparable_policies_and_bad_arguments_raise(tmp_path):
    a = random_policy(tmp_path / "a.pt")
    one = constant_policy(tmp_path / "one.pt", [0.1])
    with pytest.raises(PolicyError, match="differ in act_dim: 2 against 1"):
        compare_policies(a, one)
    with pytest.raises(PolicyError, match="not found"):
        compare_policies(a, tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="samples"):
        compare_policies(a, a, samples=0)
    with pytest.raises(ValueError, match="bound"):
        compare_policies(a, a, bound=float("inf"))


def test_cli_compare_prints_the_figures(tmp_path, capsys):
    a = constant_policy(tmp_path / "a.pt", [0.25, 0.0])
    b = constant_policy(tmp_path / "b.pt", [0.0, -0.5])
    assert main(["policy", "compare", str(a), str(b), "--samples", "5"]) == 0
    out = capsys.readouterr().out
    assert "weights_identical: False" in out and "max_action_difference: 0.5" in out
    assert "samples: 5" in out


@pytest.mark.parametrize("argv, needle", [
    (["--samples", "0"], "--samples must be >= 1, got 0"),
    (["--bound", "-1"], "--bound must be positive and finite, got -1.0"),
])
def test_cli_compare_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, needle):
    a = random_policy(tmp_path / "a.pt")
    assert main(["policy", "compare", str(a), str(a), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_cli_bad_paths_are_one_line_exit_2(tmp_path, capsys):
    a = random_policy(tmp_path / "a.pt")
    assert main(["policy", "compare", str(a), str(tmp_path / "nope.pt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.pt: not found" in err[0]
    assert main(["policy", "show", "package://other/policy.pt"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "POLICY:" in err[0] and "package://other/policy.pt" in err[0]


def test_cli_show_prints_the_recipe(tmp_path, capsys):
    recipe = {"command": ["dart-drake", "train", "--seed", "0"], "git_commit": "abc123",
              "git_dirty": True, "machine": {"cpu": "X", "openblas_core": "Haswell"},
              "versions": {"torch": "2.13.0+cpu"}}
    path = random_policy(tmp_path / "a.pt", provenance=recipe)
    assert main(["policy", "show", str(path)]) == 0
    out = capsys.readouterr().out
    assert "command: dart-drake train --seed 0" in out
    assert "commit: abc123 (uncommitted changes)" in out
    assert "machine: cpu X, openblas_core Haswell" in out and "torch 2.13.0+cpu" in out
    bare = random_policy(tmp_path / "bare.pt")
    assert main(["policy", "show", str(bare)]) == 0
    assert "recipe: none recorded" in capsys.readouterr().out
    # The shipped policy, by its package URL.
    assert main(["policy", "show", "package://dart_drake/policies/lmpc_policy.pt"]) == 0
    assert "--teacher identifier" in capsys.readouterr().out
