"""The shipped LMPC policy's model card, written from a training run and an evaluation sweep.

``python -m dart_drake.evaluation.model_card --train DIR --eval SWEEP_DIR --command "..."`` copies
``DIR/policy.pt``, ``DIR/learning_curve.png`` and the run's recipe ``DIR/train.json`` (as
``lmpc_train.json``) into ``assets/policies/`` and writes
``assets/policies/MODEL_CARD.md``: the exact command, seed, timesteps, wall time, the
learning curve and LMPC against PMPC with the same unadapted nominal model on every
configuration of the evaluation sweep (`dart-drake sweep --methods pmpc,lmpc`), and what
the adapter did there (the final psi per configuration, from the episode logs).

Episodes are compared as the paper does (steady-state error over the last 20 %, settling
time with eps = 1.01 e_ss), with one change that matters here: an episode that lost the
object counts as not settled (settling time = its full duration) and as failed, instead of
being left out of the means, which would reward dropping the hard cases.
"""

import argparse
import json
import math
import shutil
from pathlib import Path

import numpy as np

from dart_drake.evaluation.report import (
    IDENTIFICATION_TOLERANCE,
    final_friction,
    load_summaries,
)
from dart_drake.files import write_json
from dart_drake.parser import assets_dir
from dart_drake.scenario import ConfigError


def _episode_figures(summary: dict) -> tuple[float, float, bool, float]:
    """(settling time, steady-state error, ok, settling time into 5 mm) with lost objects
    counted as failures (an unsettled episode counts its full duration)."""
    ok = summary.get("status") == "ok"
    duration = float(summary.get("duration") or summary.get("sim_time_s") or math.nan)
    ts = summary.get("settling_time_s") if ok else None
    ts5 = summary.get("settling_time_5mm_s") if ok else None
    ess = summary.get("steady_state_error_m") if ok else None
    return (duration if ts is None else float(ts),
            math.inf if ess is None else float(ess), ok,
            duration if ts5 is None else float(ts5))


def compare(summaries: list[dict], methods=("pmpc", "lmpc")) -> dict:
    """Per configuration and overall: mean settling time, median and mean steady-state
    error (ok episodes), ok rate, success rate (final error <= 1 cm), per method."""
    cells: dict = {}
    for s in summaries:
        if s.get("method") not in methods or s.get("status") == "error":
            continue
        key = f"{s['object']} {float(s['mass']):g} kg mu {float(s['friction']):g}"
        ts, ess, ok, ts5 = _episode_figures(s)
        cell = cells.setdefault(key, {}).setdefault(s["method"], [])
        cell.append((ts, ess, ok, bool(s.get("success")), ts5))

    def stats(rows):
        ts = np.array([r[0] for r in rows])
        ess = np.array([r[1] for r in rows])
        finite = ess[np.isfinite(ess)]
        return {"episodes": len(rows), "settling_time_s": float(np.mean(ts)),
                "settling_time_5mm_s": float(np.mean([r[4] for r in rows])),
                "ess_mm_median": float(np.median(ess) * 1e3),
                "ess_mm_mean_ok": float(np.mean(finite) * 1e3) if finite.size else math.nan,
                "ok_rate": float(np.mean([r[2] for r in rows])),
                "success_rate": float(np.mean([r[3] for r in rows]))}

    table = {key: {m: stats(rows) for m, rows in per.items()} for key, per in cells.items()}
    overall = {}
    for m in methods:
        rows = [r for per in cells.values() for r in per.get(m, [])]
        if rows:
            overall[m] = stats(rows)
    return {"configurations": table, "overall": overall}


def adaptation_ranges(summaries: list[dict], episodes_dir) -> dict:
    """What the adapter did: per configuration, the [min, max] over its LMPC episodes of each
    psi entry at the episode's end, for the entries that moved in any episode (read from
    the episode logs ``ID.npz``, ``parameters``; episodes without one are skipped).

    Returns:
        {"names": [entry, ...], "configurations": {key: {entry: [min, max]}}}.
    """
    from dart_drake.dynamics.learned import PARAMETER_NAMES
    finals: dict = {}
    moved = np.zeros(len(PARAMETER_NAMES), dtype=bool)
    for s in summaries:
        path = Path(episodes_dir) / f"{s.get('episode_id')}.npz"
        if s.get("method") != "lmpc" or not path.exists():
            continue
        with np.load(path, allow_pickle=False) as log:
            if "parameters" not in log.files or len(log["parameters"]) == 0:
                continue
            psi = np.asarray(log["parameters"], dtype=float)
        moved |= np.any(psi != psi[0], axis=0)
        key = f"{s['object']} {float(s['mass']):g} kg mu {float(s['friction']):g}"
        finals.setdefault(key, []).append(psi[-1])
    names = [n for n, m in zip(PARAMETER_NAMES, moved) if m]
    table = {}
    for key, rows in finals.items():
        rows = np.array(rows)[:, moved]
        table[key] = {n: [float(rows[:, i].min()), float(rows[:, i].max())]
                      for i, n in enumerate(names)}
    return {"names": names, "configurations": table}


def _fmt(value, digits=2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "inf" if value == math.inf else "n/a"
    return f"{value:.{digits}f}"


def render(train: dict, comparison: dict, command: str, eval_command: str,
           eval_info: dict, adaptation: dict | None = None) -> str:
    """The model card's Markdown text (``adaptation``: :func:`adaptation_ranges`)."""
    cfg = train.get("config", {})
    lines = [
        "# LMPC policy `lmpc_policy.pt`: model card",
        "",
        "A PPO actor (stable-baselines3, torch; exported to dart_drake's safe format, loaded",
        "with `torch.load(weights_only=True)`) that the `PpoParameterAdapter` runs every MPC",
        "period to move the LMPC model's psi (the adapted entries are in the policy's",
        "metadata, `parameter_names`).",
        "",
        "## Training",
        "",
        f"* Command: `{command}`",
        f"* Seed: {cfg.get('seed')}; timesteps: {train.get('timesteps')}; workers: "
        f"{cfg.get('workers')}; wall time: {train.get('wall_time_s', math.nan) / 60:.1f} min "
        f"({train.get('steps_per_second', math.nan):.1f} env steps/s) on a 2-core CPU machine.",
        f"* PPO: lr {cfg.get('learning_rate')}, value coef {cfg.get('vf_coef')}, entropy "
        f"{cfg.get('ent_coef')}, n_steps {cfg.get('n_steps')}, batch {cfg.get('batch_size')}, "
        f"epochs {cfg.get('n_epochs')}, gamma {cfg.get('gamma')}, GAE {cfg.get('gae_lambda')}, "
        f"clip {cfg.get('clip_range')}, MLP {cfg.get('net_arch')} tanh.",
        f"* Environment: gimbal station, {cfg.get('episode_seconds')} s episodes, domain-"
        "randomised over the paper's 18 configurations (cube / cylinder / sphere, 1 or 2 kg,",
        "  mu 0.05 / 0.1 / 0.2) and goals at 0.08-0.12 m; the MPC's nominal model assumes",
        "  mu = 0.1 for every object (`TrainingEnvConfig.nominal_friction`).",
        "",
        "![learning curve](lmpc_learning_curve.png)",
        "",
        "## Evaluation: LMPC vs PMPC with the same unadapted nominal model",
        "",
        f"* Command: `{eval_command}`",
        f"* {eval_info.get('text', '')}",
        "* Lost objects count as failures: settling time = episode duration, e_ss = inf",
        "  (the median then shows whether most episodes lost the object).",
        "",
        "| Configuration | Method | Episodes | Settling time (s) | Into 5 mm (s) | "
        "e_ss median (mm) | e_ss mean of ok (mm) | Kept on tray | Success (<= 1 cm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, per in comparison["configurations"].items():
        for m, st in sorted(per.items()):
            lines.append(
                f"| {key} | {m.upper()} | {st['episodes']} | {_fmt(st['settling_time_s'])} | "
                f"{_fmt(st['settling_time_5mm_s'])} | {_fmt(st['ess_mm_median'])} | "
                f"{_fmt(st['ess_mm_mean_ok'])} | {st['ok_rate']:.0%} | {st['success_rate']:.0%} |")
    lines += ["", "Overall:", "",
              "| Method | Episodes | Settling time (s) | Into 5 mm (s) | e_ss median (mm) | "
              "e_ss mean of ok (mm) | Kept on tray | Success |",
              "|---|---|---|---|---|---|---|---|"]
    for m, st in comparison["overall"].items():
        lines.append(f"| {m.upper()} | {st['episodes']} | {_fmt(st['settling_time_s'])} | "
                     f"{_fmt(st['settling_time_5mm_s'])} | {_fmt(st['ess_mm_median'])} | "
                     f"{_fmt(st['ess_mm_mean_ok'])} | {st['ok_rate']:.0%} | "
                     f"{st['success_rate']:.0%} |")
    verdict = eval_info.get("verdict")
    if verdict:
        lines += ["", verdict]
    if adaptation and adaptation["names"] and adaptation["configurations"]:
        names = adaptation["names"]
        lines += ["", "## What the adapter did", "",
                  "psi at the end of each LMPC episode, min-max over the configuration's "
                  "episodes (the entries that moved"
                  + (f"; the nominal model has mu = {adaptation['nominal_friction']:g}"
                     if adaptation.get("nominal_friction") is not None else "") + "):", "",
                  "| Configuration | " + " | ".join(names) + " |",
                  "|---|" + "---|" * len(names)]
        for key, ranges in adaptation["configurations"].items():
            lines.append(f"| {key} | " + " | ".join(
                f"{ranges[n][0]:.3f}-{ranges[n][1]:.3f}" for n in names) + " |")
    return "\n".join(lines) + "\n"


def verdict(comparison: dict) -> str:
    """The card's line on the target: LMPC beats the unadapted PMPC on settling time and
    median steady-state error (`compare`'s overall figures of both methods)."""
    p, lm = comparison["overall"]["pmpc"], comparison["overall"]["lmpc"]
    met = (lm["settling_time_s"] < p["settling_time_s"]
           and lm["ess_mm_median"] < p["ess_mm_median"])
    return (f"**Target (LMPC beats unadapted PMPC on settling time and steady-state error): "
            f"{'met' if met else 'not met'}** - settling time "
            f"{lm['settling_time_s']:.2f} vs {p['settling_time_s']:.2f} s, median e_ss "
            f"{_fmt(lm['ess_mm_median'])} vs {_fmt(p['ess_mm_median'])} mm, kept on tray "
            f"{lm['ok_rate']:.0%} vs {p['ok_rate']:.0%}.")


def write_model_card(train_dir, eval_dir, command: str, eval_command: str,
                     out_dir=None) -> Path:
    """Copies the policy, its learning curve and train.json and writes MODEL_CARD.md;
    returns its path."""
    train_dir, eval_dir = Path(train_dir), Path(eval_dir)
    if out_dir is None:
        root = assets_dir()
        if not isinstance(root, Path):  # e.g. an installed, multiplexed resource
            raise ConfigError(f"the package's assets {root!r} are not one directory: "
                              "give --out")
        out_dir = root / "policies"
    out_dir = Path(out_dir)
    train_json = train_dir / "train.json"
    if not train_json.exists():
        raise ConfigError(f"no training summary {str(train_json)!r}")
    train = json.loads(train_json.read_text())
    summaries = load_summaries(eval_dir)
    comparison = compare(summaries)
    overall = comparison["overall"]
    info = {"text": f"{len(summaries)} episode files in the sweep directory."}
    if {"pmpc", "lmpc"} <= overall.keys():
        info["verdict"] = verdict(comparison)
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(train_dir / "policy.pt", out_dir / "lmpc_policy.pt")
    shutil.copyfile(train_json, out_dir / "lmpc_train.json")  # The recipe ships beside it.
    if (train_dir / "learning_curve.png").exists():
        shutil.copyfile(train_dir / "learning_curve.png", out_dir / "lmpc_learning_curve.png")
    write_json(out_dir / "lmpc_evaluation.json", comparison, "model card directory")
    card = out_dir / "MODEL_CARD.md"
    adaptation = adaptation_ranges(summaries, eval_dir / "episodes")
    if (eval_dir / "scenario.yaml").exists():  # The sweep's manifest: its nominal model.
        from dart_drake.scenario import LoadScenario
        adaptation["nominal_friction"] = LoadScenario(
            data=(eval_dir / "scenario.yaml").read_text()).model.friction
    card.write_text(render(train, comparison, command, eval_command, info, adaptation))
    return card


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", required=True, help="the `dart-drake train --out` dir")
    parser.add_argument("--eval", required=True, help="the evaluation sweep's --out dir")
    parser.add_argument("--command", required=True, help="the exact training command")
    parser.add_argument("--eval-command", required=True, help="the exact sweep command")
    parser.add_argument("--out", help="destination (default: the package's assets/policies)")
    parser.add_argument("--heldout-seed", type=int,
                        help="the evaluation is a held-out sweep (pmpc, pmpc_nominal, rmpc, "
                             "lmpc) on this goal seed: write the held-out card")
    parser.add_argument("--development", help="with --heldout-seed: a Markdown file of lines "
                                              "on how the policy was chosen")
    args = parser.parse_args(argv)
    if args.heldout_seed is not None:
        development = (Path(args.development).read_text().splitlines()
                       if args.development else [])
        print(write_heldout_card(args.train, args.eval, command=args.command,
                                 eval_command=args.eval_command, seed=args.heldout_seed,
                                 development=development, out_dir=args.out))
        return 0
    print(write_model_card(args.train, args.eval, args.command, args.eval_command, args.out))
    return 0



# ------------------------------------------------------------- the held-out evaluation card


def _figures(summary: dict) -> tuple[float, float]:
    """(e_ss mm, time into 5 mm s) with a lost episode infinite in both and one never
    inside 5 mm infinite in the second (as `report.method_summary` counts them)."""
    ok = summary.get("status") == "ok"
    ess = summary.get("steady_state_error_m") if ok else None
    t5 = summary.get("settling_time_5mm_s") if ok else None
    return (math.inf if ess is None else 1e3 * float(ess),
            math.inf if t5 is None else float(t5))


def heldout_evaluation(summaries: list[dict], episodes_dir, reference: str = "lmpc",
                       others=("rmpc", "pmpc_nominal")) -> dict:
    """What the card says about a held-out sweep, from its episode files.

    Per configuration (object, mass, friction) and per method: each goal's e_ss (mm) and
    time into 5 mm (s) (`_figures`) and, for RMPC and LMPC, the friction planned with at
    the end (`FRICTION_COLUMNS`). Per configuration and per other method: the paired
    differences ``reference - other`` over the goals both kept, their mean with the 95 %
    bootstrap interval (`stats.bootstrap_interval`, None under 2 pairs), and which method
    has the lower mean over all goals (a lost episode counts as infinite). The methods'
    rows of the sweep table (`report.method_rows`) come too.
    """
    from dart_drake.evaluation.report import method_rows
    from dart_drake.evaluation.stats import bootstrap_interval
    cells: dict = {}
    for s in summaries:
        if s.get("status") == "error":
            continue
        key = f"{s['object']} {float(s['mass']):g} kg mu {float(s['friction']):g}"
        ess, t5 = _figures(s)
        goal = {"ess_mm": ess, "t5_s": t5, "friction_final": final_friction(s, episodes_dir),
                "true_friction": float(s["friction"]), "object": s["object"]}
        if s.get("model_friction") is not None:  # (recorded since the paper's protocol)
            goal["model_friction"] = float(s["model_friction"])
        if s.get("identifier_mu_estimate") is not None:  # (logged since 9809302)
            goal["identifier_estimate"] = float(s["identifier_mu_estimate"])
        cells.setdefault(key, {}).setdefault(s["method"], {})[int(s.get("goal_index", 0))] = goal
    table = {}
    for key, per in cells.items():
        row = {"methods": per, "versus": {}}
        mine = per.get(reference, {})
        for other in others:
            theirs = per.get(other, {})
            goals = sorted(set(mine) & set(theirs))
            if not goals:
                continue
            versus = {}
            for metric in ("ess_mm", "t5_s"):
                a = np.array([mine[g][metric] for g in goals])
                b = np.array([theirs[g][metric] for g in goals])
                finite = np.isfinite(a) & np.isfinite(b)
                d = a[finite] - b[finite]
                if len(d) < 2:
                    interval = None
                elif np.ptp(d) == 0:  # The bootstrap of equal values is that value.
                    interval = (float(d[0]), float(d[0]))
                else:
                    interval = bootstrap_interval(d)
                versus[metric] = {
                    "pairs": int(finite.sum()), "goals": len(goals),
                    "mean_difference": float(np.mean(d)) if len(d) else None,
                    "interval": list(interval) if interval is not None else None,
                    "lower": bool(np.mean(a) < np.mean(b)),  # inf < inf is False
                    "equal": bool(np.array_equal(a, b))}
            row["versus"][other] = versus
        table[key] = row
    result = {"reference": reference, "others": list(others), "configurations": table,
              "method_rows": method_rows(summaries)}
    rest = _sweep_rest_caution(Path(episodes_dir).parent / "base_scenario.yaml")
    if rest is not None:  # (sweeps since 0a90d7c: the identifier's caution at rest)
        result["rest_caution"] = rest
    return result


def _sweep_rest_caution(base_scenario: Path) -> float | None:
    """``friction_rls.rest_caution`` as a sweep's base_scenario.yaml states it; None for a
    sweep written before the setting existed (the caution then held at rest too)."""
    if not base_scenario.is_file():
        return None
    from dart_drake.scenario import LayerSets, LoadScenario
    text = base_scenario.read_text()
    if not LayerSets(text, "friction_rls.rest_caution"):
        return None
    return float(LoadScenario(data=text).friction_rls.rest_caution)


def _rest_caution_text(evaluation: dict) -> str:
    rest = evaluation.get("rest_caution")
    if rest is None:
        return ""
    return (f" while the object moves, and `friction_rls.rest_caution` (here {rest:g}) "
            f"below it once the object has rested after sliding")


def _interval_text(v: dict, unit: str, digits: int) -> str:
    if v["mean_difference"] is None:
        return "n/a (lost)"
    if v["equal"]:
        return "0 (identical)"
    text = f"{v['mean_difference']:+.{digits}f} {unit}"
    if v["interval"] is not None:
        text += f" [{v['interval'][0]:+.{digits}f}, {v['interval'][1]:+.{digits}f}]"
    if v["pairs"] < v["goals"]:
        text += f" ({v['pairs']} of {v['goals']} kept by both)"
    return text


def _significance_text(ref: str, other: str, compared) -> str:
    """How many of the ``compared`` (rough: not the placebo spheres) configurations' 95 %
    intervals exclude zero, each way, per metric."""
    parts = []
    for metric, name in (("ess_mm", "e_ss"), ("t5_s", "time into 5 mm")):
        intervals = [v[metric]["interval"] for _, v in compared
                     if v[metric]["interval"] is not None]
        better = sum(hi < 0 for lo, hi in intervals)
        worse = sum(lo > 0 for lo, hi in intervals)
        parts.append(f"{name}: {better} favour {ref.upper()} and {worse} favour "
                     f"{other.upper()}")
    return (f"Of the {len(compared)} cube and cylinder configurations, intervals that exclude "
            "zero (" + "; ".join(parts) + "). ")


def _frictions_text(evaluation: dict) -> str:
    """Whether the evaluation's frictions are the training grid's (`grid.FRICTIONS`)."""
    from dart_drake.grid import FRICTIONS
    seen = sorted({float(g["true_friction"]) for c in evaluation["configurations"].values()
                   for goals in c["methods"].values() for g in goals.values()})
    names = " / ".join(f"{f:g}" for f in seen)
    trained = [f for f in seen if any(abs(f - t) < 1e-12 for t in FRICTIONS)]
    if not trained:
        return f"the frictions {names} are none of the training grid's."
    if len(trained) == len(seen):
        return f"the frictions {names} are the training grid's (the goals are new)."
    return (f"of the frictions {names}, " + " / ".join(f"{f:g}" for f in trained)
            + " are the training grid's.")


def _small_sample_text(compared) -> str:
    """A warning when the intervals rest on too few goals to be evidence."""
    goals = min((v["ess_mm"]["goals"] for _, v in compared), default=0)
    if goals >= 5:
        return ""
    return (f" With {goals} goals per configuration, an interval only spans the paired "
            "differences seen: it shows their spread, not a confidence a larger sample would "
            "keep.")


def _alike_text(ref: str, other: str, configs: dict, compared) -> str:
    """Against the unadapted nominal model: issue 17's target 2 (lower in >= 14 of 18
    configurations) counts configurations where both methods plan with the same friction,
    the spheres (friction does not enter the model) and those whose friction is the nominal
    one. The card says how many that leaves and how many of them `ref` wins."""
    def nominal(key):
        goals = configs[key]["methods"].get(other, {})
        frictions = {g.get("model_friction") for g in goals.values()}
        return frictions.pop() if len(frictions) == 1 else None
    alike = [k for k, _ in compared if k.startswith("sphere")
             or (nominal(k) is not None
                 and math.isclose(nominal(k), next(iter(
                     configs[k]["methods"][other].values()))["true_friction"]))]
    if not any(not k.startswith("sphere") for k in alike):
        return ""
    rest = [(k, v) for k, v in compared if k not in alike]
    return (f" Issue 17's target 2 asks {ref.upper()} to beat {other.upper()} on both metrics "
            f"in at least 14 of 18 configurations. In {len(alike)} of these {len(compared)} "
            f"the two plan with "
            f"the same friction (the spheres, and the configurations whose friction is the "
            f"nominal model's), so at most {len(rest)} can show what adaptation buys. Of "
            f"those {len(rest)}, {ref.upper()} has the lower mean e_ss in "
            f"{sum(v['ess_mm']['lower'] for _, v in rest)} and reaches 5 mm sooner in "
            f"{sum(v['t5_s']['lower'] for _, v in rest)}.")


def _matches_text(ref: str, other: str, compared) -> str:
    """Against the other adaptive method: issue 17's target 2 asks `ref` at least to match
    it. The card names each configuration where an interval excludes zero in the other's
    favour (where `ref` does not match it), and says how many favour `ref`."""
    names = {"ess_mm": ("e_ss", "mm"), "t5_s": ("time into 5 mm", "s")}
    worse = [f"{key} ({names[m][0]} {v[m]['mean_difference']:+.2f} {names[m][1]})"
             for key, v in compared for m in names
             if v[m]["interval"] is not None and v[m]["interval"][0] > 0]
    better = sum(v[m]["interval"] is not None and v[m]["interval"][1] < 0
                 for _, v in compared for m in names)
    head = f" Issue 17's target 2 asks {ref.upper()} at least to match {other.upper()}."
    if not worse:
        return (f"{head} No interval excludes zero in {other.upper()}'s favour: within this "
                f"sample's resolution it matches; {better} of the intervals favour "
                f"{ref.upper()}.")
    return (f"{head} It does not everywhere: {len(worse)} intervals exclude zero in "
            f"{other.upper()}'s favour, " + ", ".join(worse) + f"; {better} favour "
            f"{ref.upper()}.")


def _placebo_text(placebo: list[dict]) -> str:
    """The card's sentence on the sphere configurations, where friction does not enter the
    model: the largest difference there is what the comparison cannot resolve."""
    if not placebo:
        return "No sphere configurations (the placebo) in this sweep."
    worst = {m: max((abs(v[m]["mean_difference"]) for v in placebo
                     if v[m]["mean_difference"] is not None), default=math.nan)
             for m in ("ess_mm", "t5_s")}
    return (f"Spheres are the placebo (friction does not enter their model): the largest "
            f"mean difference over their {len(placebo)} configurations, "
            f"{worst['ess_mm']:.3f} mm in e_ss and {worst['t5_s']:.3f} s into 5 mm, is the "
            f"noise floor of this comparison.")


def render_heldout(train: dict, evaluation: dict, *, command: str, eval_command: str,
                   seed: int, development: list[str] = ()) -> str:
    """The Markdown of a model card whose evaluation is a held-out sweep
    (`heldout_evaluation`); ``development`` holds the card's lines on how the shipped policy
    was chosen (on other episodes)."""
    cfg = train.get("config", {})
    recipe = train.get("recipe", {})
    cloning = recipe.get("cloning") or {}
    ref, others = evaluation["reference"], evaluation["others"]
    lines = [
        "# LMPC policy `lmpc_policy.pt`: model card",
        "",
        "A PPO actor (stable-baselines3, torch; exported to dart_drake's safe format, loaded",
        "with `torch.load(weights_only=True)`) that the `PpoParameterAdapter` runs every MPC",
        "period to move the LMPC model's friction (psi entries `mu_x`, `mu_y`). Its",
        "observation holds, besides the object, tilt and prediction-error frames, the friction",
        "identifier's planned mu and standard deviation (`ppo_adapter.identifier`): PPO started",
        "from a behaviour clone of `IdentifierTeacher`, the policy that follows the identifier.",
        "",
        "## Training",
        "",
        f"* Command: `{command}`",
        f"* Seed: {cfg.get('seed')}; workers: {cfg.get('workers')}; wall time "
        f"{train.get('wall_time_s', math.nan) / 60:.1f} min on a 2-core CPU machine, cloning "
        "included.",
    ]
    if cloning:
        lines.append(
            f"* Behaviour cloning: {cloning.get('env_steps')} env steps of the teacher (action "
            f"noise std {cfg.get('bc_noise')}), {cloning.get('samples')} samples with the "
            f"redrawn copies; the actor's mean squared action error on the held-out tenth "
            f"{cloning.get('actor_test_mse', math.nan):.4f} (the teacher's actions have variance "
            f"{cloning.get('teacher_action_variance', math.nan):.3f}); "
            f"{cloning.get('wall_time_s', math.nan) / 60:.1f} min.")
    ppo_steps = recipe.get('timesteps_done', train.get('timesteps'))
    lines += [
        "* PPO: none (`--timesteps 0`): the shipped policy is the behaviour clone." if
        ppo_steps == 0 else
        f"* PPO: {ppo_steps} env steps (budget "
        f"{cfg.get('timesteps')}), lr {cfg.get('learning_rate')}, entropy {cfg.get('ent_coef')}, "
        f"n_steps {cfg.get('n_steps')}, batch {cfg.get('batch_size')}, epochs "
        f"{cfg.get('n_epochs')}, clip {cfg.get('clip_range')}, MLP {cfg.get('net_arch')} tanh; "
        f"reward weights {recipe.get('reward_weights')}.",
        "* Environment: gimbal station, domain-randomised over the paper's 18 configurations "
        "(mu 0.05 / 0.1 / 0.2) and goals at 0.08-0.12 m; the MPC's nominal model has mu 0.1.",
        "",
    ]
    if train.get("learning_curve"):
        lines += ["![learning curve](lmpc_learning_curve.png)", ""]
    if development:
        lines += ["## Choice of the shipped policy (development episodes)", "",
                  *development, ""]
    lines += [
        f"## Held-out evaluation (goal seed {seed})",
        "",
        f"* Command: `{eval_command}`",
        f"* Goal seed {seed} was drawn for held-out evaluations and used by no training, "
        f"tuning or selection run; {_frictions_text(evaluation)}",
        "* Lost objects count as an infinite error and as never inside 5 mm.",
        "",
        "Per method (`dart-drake report`'s rows of the sweep):",
        "",
    ]
    from dart_drake.evaluation.report import METHOD_TABLE_HEADER
    lines += [METHOD_TABLE_HEADER, "|" + "---|" * 9, *evaluation["method_rows"], ""]
    configs = evaluation["configurations"]
    for other in others:
        compared = [(k, c["versus"][other]) for k, c in configs.items() if other in c["versus"]]
        lower_e = sum(v["ess_mm"]["lower"] for _, v in compared)
        lower_t = sum(v["t5_s"]["lower"] for _, v in compared)
        placebo = [v for k, v in compared if k.startswith("sphere")]
        rough = [(k, v) for k, v in compared if not k.startswith("sphere")]
        lines += [
            f"### {ref.upper()} - {other.upper()}, per configuration",
            "",
            f"Mean paired difference over the goals ({ref.upper()} minus {other.upper()}; "
            "negative favours "
            f"{ref.upper()}) with its 95 % bootstrap interval. {ref.upper()} has the lower mean "
            f"e_ss in {lower_e} and reaches 5 mm sooner on average in {lower_t} of "
            f"{len(compared)} configurations. {_significance_text(ref, other, rough)}"
            f"{_placebo_text(placebo)}"
            + (_alike_text(ref, other, configs, compared) if other == "pmpc_nominal" else "")
            + (_matches_text(ref, other, rough) if other == "rmpc" else "")
            + _small_sample_text(compared),
            "",
            "| Configuration | e_ss difference | Time into 5 mm difference |",
            "|---|---|---|"]
        for key, v in rough + [(k, v) for k, v in compared if k.startswith("sphere")]:
            lines.append(f"| {key} | {_interval_text(v['ess_mm'], 'mm', 2)} | "
                         f"{_interval_text(v['t5_s'], 's', 2)} |")
        lines.append("")
    rows, estimate_rows = [], []
    within = cubes = estimated = estimate_within = 0
    for key, c in configs.items():
        for method in (ref,):  # (RMPC's identification: docs/rmpc.md)
            goals = c["methods"].get(method, {})
            finals = [g["friction_final"] for g in goals.values()
                      if g["friction_final"] is not None]
            if not finals or next(iter(goals.values()))["object"] == "sphere":
                continue
            true = next(iter(goals.values()))["true_friction"]
            rows.append(f"| {key} | {method.upper()} | " + ", ".join(f"{f:.3f}" for f in finals)
                        + f" | {max(abs(f / true - 1.0) for f in finals):.0%} |")
            if method == ref and key.startswith("cube"):
                cubes += len(finals)
                within += sum(abs(f / true - 1.0) <= IDENTIFICATION_TOLERANCE for f in finals)
            # Sweeps since the identifier was logged: its estimate beside the plan's mu.
            estimates = [g.get("identifier_estimate") for g in goals.values()
                         if g.get("identifier_estimate") is not None]
            if estimates:
                estimate_rows.append(
                    f"| {key} | " + ", ".join(f"{f:.3f}" for f in estimates)
                    + f" | {max(abs(f / true - 1.0) for f in estimates):.0%} |")
                if key.startswith("cube"):
                    estimated += len(estimates)
                    estimate_within += sum(abs(f / true - 1.0) <= IDENTIFICATION_TOLERANCE
                                           for f in estimates)
    lines += [f"### The friction {ref.upper()} plans with at the end", "",
              f"On cubes, {ref.upper()}'s ends within {IDENTIFICATION_TOLERANCE:.0%} of the true "
              f"friction in {within} of {cubes} episodes.", "",
              "| Configuration | Method | Final mu per goal | Largest relative error |",
              "|---|---|---|---|", *rows]
    if estimate_rows:
        lines += ["", "### The friction identifier's estimate at the end", "",
                  f"The friction identifier that {ref.upper()}'s policy observes reports a "
                  f"planned mu `friction_rls.caution` standard deviations below its "
                  f"estimate{_rest_caution_text(evaluation)}, which is what the policy was "
                  f"cloned to follow. On cubes "
                  f"the estimate ends within {IDENTIFICATION_TOLERANCE:.0%} of the true "
                  f"friction in {estimate_within} of {estimated} episodes.", "",
                  "| Configuration | Final estimate per goal | Largest relative error |",
                  "|---|---|---|", *estimate_rows]
    return "\n".join(lines) + "\n"


def write_heldout_card(train_dir, eval_dir, *, command: str, eval_command: str, seed: int,
                       development: list[str] = (), out_dir=None) -> Path:
    """Ships the policy with its recipe and learning curve and writes MODEL_CARD.md with
    `render_heldout` over the held-out sweep `eval_dir`; the evaluation goes beside it as
    ``lmpc_evaluation.json`` (with what the card was given and `eval_dir` as given, e.g.
    relative to the checkout, so that a test can rebuild it).
    Returns the card's path."""
    train_dir, eval_dir = Path(train_dir), Path(eval_dir)
    if out_dir is None:
        out_dir = assets_dir() / "policies"
    out_dir = Path(out_dir)
    train = json.loads((train_dir / "train.json").read_text())
    evaluation = heldout_evaluation(load_summaries(eval_dir), eval_dir / "episodes")
    evaluation["card"] = {"command": command, "eval_command": eval_command, "seed": seed,
                          "development": list(development), "eval_dir": eval_dir.as_posix()}
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(train_dir / "policy.pt", out_dir / "lmpc_policy.pt")
    shutil.copyfile(train_dir / "train.json", out_dir / "lmpc_train.json")
    curve = out_dir / "lmpc_learning_curve.png"
    if train.get("learning_curve") and (train_dir / "learning_curve.png").exists():
        shutil.copyfile(train_dir / "learning_curve.png", curve)
    elif curve.exists():
        curve.unlink()  # A previous policy's curve.
    write_json(out_dir / "lmpc_evaluation.json", evaluation, "model card directory")
    card = out_dir / "MODEL_CARD.md"
    card.write_text(render_heldout(train, evaluation, command=command,
                                   eval_command=eval_command, seed=seed,
                                   development=development))
    return card


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
