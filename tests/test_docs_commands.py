"""The `dart-drake run` commands the docs give to reproduce an episode print what the docs say.

Each case: the doc, text that must appear in it verbatim (the command's distinctive part, so
an edit of the command without this test fails), the command's arguments, and the figures
the doc states (e_ss in mm to the doc's two decimals, the time into 5 mm in s to its three).
A committed sweep's scenario file predates the fields added after it, so a command that
reproduces an old episode pins the settings it ran with; this test is what notices when a
new default changes such an episode (docs/mpc.md's 3.606 s cylinder went unnoticed that way).

One episode is one trajectory, and the machine changes trajectories. numpy's BLAS kernel:
the figures were measured with OpenBLAS's Haswell kernel, and with Sandybridge every one of
these episodes ends elsewhere (RMPC's 90.97 mm cylinder at 0.06 mm), so the test runs where
numpy's OpenBLAS uses the Haswell kernel and is skipped, saying why, where it does not.
numpy's SIMD paths (`provenance.numpy_simd`): the figures were measured on a CPU with
AVX-512 (numpy's X86_V4 paths; the set was not recorded then); on 2026-12-25 a CPU whose
numpy found X86_V3 alone (AVX2, no AVX-512) gave 19 of the 21 the same and two others,
which the docs give too (`ELSEWHERE`). The claims that must hold on any CPU are the
closed-loop tests' (replicas) and the sweeps'.
"""

import json
import math
from pathlib import Path

import pytest

from dart_drake import cli
from dart_drake.rl.provenance import numpy_simd, openblas_core

ROOT = Path(__file__).resolve().parent.parent
#: The OpenBLAS kernel the docs' single-episode figures were measured with.
KERNEL = "Haswell"


pytestmark = pytest.mark.slow

_CUBE_025 = ["--method", "pmpc", "--scenario", "docs/lmpc/heldout_1686/base_scenario.yaml",
             "--station", "dual_arm", "--object", "cube", "--mass", "1", "--friction", "0.25",
             "--goal", "0.048620271279675394", "0.06818790086901275", "--duration", "10"]
_GATE_OFF = ("{mpc: {breakaway_retry_lost: false, breakaway_retry_overshoot: false,\n    "
             "breakaway_record_first_try: false}}")
_CYL_G06 = ["--method", "pmpc", "--scenario", "docs/results/table2_rest/base_scenario.yaml",
            "--station", "dual_arm", "--object", "cylinder", "--mass", "2", "--friction",
            "0.2", "--goal", "0.07464438692133536", "-0.0829176782442061", "--duration", "6"]
_LOST_G03 = ["--method", "pmpc", "--scenario", "docs/results/table2_heading/base_scenario.yaml",
             "--station", "dual_arm", "--object", "cylinder", "--mass", "1", "--friction",
             "0.1", "--goal", "0.07984627068152382", "-0.08096683602352008", "--duration", "4"]
_RMPC_G11 = ["--method", "rmpc", "--scenario", "docs/results/table2_heading/base_scenario.yaml",
             "--protocol", "paper", "--station", "dual_arm", "--object", "cylinder", "--mass",
             "1", "--friction", "0.2", "--goal", "-0.07837797853736446",
             "-0.028405854607824372", "--duration", "20", "--seed", "1196138952"]
_CYL_G04 = ["--method", "pmpc", "--scenario", "docs/results/table2_heading/base_scenario.yaml",
            "--protocol", "paper", "--station", "dual_arm", "--object", "cylinder", "--mass",
            "1", "--friction", "0.2", "--goal", "-0.015221412595165818",
            "-0.10324336559927037", "--duration", "4", "--seed", "777547899"]
_CYL_M2_G09 = _CYL_G04[:11] + ["2", "--friction", "0.2", "--goal", "-0.032842359349295795",
                               "-0.10342207153340159", "--duration", "4", "--seed",
                               "1902987227"]
_CYL_G00 = _CYL_G04[:15] + ["0.08845655188164207", "0.041557579324487184", "--duration", "4",
                            "--seed", "1890328632"]
_CUBE_G15 = ["--method", "pmpc", "--scenario", "docs/results/table2_7465/base_scenario.yaml",
             "--protocol", "paper", "--station", "dual_arm", "--object", "cube", "--mass", "1",
             "--friction", "0.2", "--goal", "-0.004704564681799119", "-0.08241972545104158",
             "--duration", "20", "--seed", "549092995"]
_CUBE_G12 = _CUBE_G15[:13] + ["0.1", "--goal", "-0.06290560528288174", "-0.09586206148168404",
                              "--duration", "20", "--seed", "162270751"]
_EDGE_CUBE = ["--method", "lmpc", "--scenario", "docs/mpc/continued_u8_4560/base_scenario.yaml",
              "--protocol", "paper", "--station", "dual_arm", "--object", "cube", "--mass",
              "2", "--friction", "0.2", "--goal", "0.0031757453463347033",
              "0.11957764036123064", "--duration", "10", "--seed", "1938473448"]
_EDGE_CUBE_D0 = _EDGE_CUBE[:3] + ["docs/simulation/dissipation_d0_4560/base_scenario.yaml",
                                  *_EDGE_CUBE[4:]]
_RECORD_OFF = "{mpc: {breakaway_record_first_try: false}}"
_UPDATES_8 = "{mpc: {breakaway_updates: 8}}"
_AT_71A7E82 = ("{mpc: {breakaway_retry_lost: false, breakaway_retry_overshoot: false}, "
               "friction_rls: {floor_release_time: 0.0}}")
_HEADING_OFF_AT_71A7E82 = ("{model: {cylinder_heading: false}, mpc: {breakaway_retry_lost: "
                           "false, breakaway_retry_overshoot: false}, friction_rls: "
                           "{floor_release_time: 0.0}}")

#: (id, doc, text in the doc, argv, e_ss mm or None for an object lost, time into 5 mm s
#: or None for never[, contact_friction_per_mu to the doc's three decimals, for a
#: --contact-window command[, contact_friction_per_mu_breakaway likewise]])
CASES = [
    ("cube_mu025_gate_off", "docs/mpc.md", "--scenario-text '" + _GATE_OFF + "'",
     _CUBE_025 + ["--scenario-text", _GATE_OFF], 6.80, None),
    ("cube_mu025", "docs/mpc.md", "it ends 0.85 mm off, inside 5 mm at\n2.028 s",
     _CUBE_025, 0.85, 2.028),
    ("cylinder_g06_heading_off", "docs/mpc.md",
     "--goal 0.07464438692133536 -0.0829176782442061 --duration 6 --out results/cyl_g06 \\\n"
     "    --scenario-text '{model: {cylinder_heading: false}}'",
     _CYL_G06 + ["--scenario-text", "{model: {cylinder_heading: false}}"], 0.73, 3.606),
    ("lost_g03", "docs/mpc.md", "# 0.18 mm; with --scenario-text "
     "'{mpc: {breakaway_retry_lost: false}}': 2.37 mm", _LOST_G03, 0.18, 0.702),
    ("lost_g03_retry_off", "docs/mpc.md", "'{mpc: {breakaway_retry_lost: false}}': 2.37 mm",
     _LOST_G03 + ["--scenario-text", "{mpc: {breakaway_retry_lost: false}}"], 2.37, 0.702),
    ("rmpc_g11_at_71a7e82", "docs/results/README.md", "90.97 mm again", _RMPC_G11
     + ["--scenario-text", _AT_71A7E82], 90.97, None),
    ("rmpc_g11_heading_off", "docs/results/README.md",
     "it settles: 0.20 mm, inside 5 mm at 1.46 s",
     _RMPC_G11 + ["--scenario-text", _HEADING_OFF_AT_71A7E82], 0.20, 1.458),
    ("rmpc_g11", "docs/results/README.md", "ends 0.18 mm off (inside 5 mm at 10.47 s)",
     _RMPC_G11, 0.18, 10.47),
    ("cylinder_g04_slide", "docs/mpc.md", "--contact-window 1.55 1.8 --out results/cyl_g04\n"
     "# 0.84 mm, inside 5 mm at 2.356 s; contact_friction_per_mu 0.588",
     _CYL_G04 + ["--contact-window", "1.55", "1.8"], 0.84, 2.356, 0.588),
    ("cylinder_g04_transit", "docs/mpc.md", "--contact-window 0 1.2 (the transit): "
     "contact_friction_per_mu 1.088", _CYL_G04 + ["--contact-window", "0", "1.2"], 0.84,
     2.356, 1.088),
    ("cylinder_m2_g09_slide", "docs/mpc.md", "0.745 over its slides after 1 s (`--mass 2 "
     "--goal -0.032842359349295795 -0.10342207153340159 --seed 1902987227 --contact-window 1 "
     "4`; 0.69 mm, inside 5 mm at 2.122 s)",
     _CYL_M2_G09 + ["--contact-window", "1", "4"], 0.69, 2.122, 0.745),
    ("cylinder_g00", "docs/mpc.md", "`--goal 0.08845655188164207 0.041557579324487184 --seed "
     "1890328632 --contact-window 0 4`)\nreads 1.022",
     _CYL_G00 + ["--contact-window", "0", "4"], 0.79, 0.784, 1.022),
    ("cylinder_g04_whole", "docs/mpc.md", "`contact_friction_per_mu_breakaway`; over the "
     "whole of the 1 kg cylinder's episode above,\n0.875 against 0.916 over all its slides",
     _CYL_G04 + ["--contact-window", "0", "4"], 0.84, 2.356, 0.916, 0.875),
    ("cube_g15_7465", "docs/mpc.md", "--out results/cube_g15\n  # 0.38 mm, inside 5 mm at "
     "1.914 s", _CUBE_G15, 0.38, 1.914),
    ("cube_g15_7465_record_off", "docs/mpc.md", "with --scenario-text '" + _RECORD_OFF
     + "': 6.64 mm, never", _CUBE_G15 + ["--scenario-text", _RECORD_OFF], 6.64, None),
    ("cube_g12_7465_updates_8", "docs/mpc.md", "--scenario-text '" + _UPDATES_8
     + "' --out results/cube_g12\n  # 0.20 mm", _CUBE_G12 + ["--scenario-text", _UPDATES_8],
     0.20, 0.932),
    ("cube_g12_7465", "docs/mpc.md", "without the --scenario-text (the sweep's file says 4): "
     "2.67 mm", _CUBE_G12, 2.67, 0.932),
    ("edge_cube_slide", "docs/simulation.md", "--contact-window 1.85 2.06 --out "
     "results/edge_cube\n# dropped at 2.17 s; contact_friction_per_mu 0.562, "
     "contact_friction_per_mu_breakaway 0.393", [*_EDGE_CUBE, "--contact-window", "1.85",
                                                 "2.06"], None, None, 0.562, 0.393),
    ("edge_cube_before", "docs/simulation.md", "the same with --contact-window 0 1.84 (before "
     "the last slide): 0.898 and 0.784", [*_EDGE_CUBE, "--contact-window", "0", "1.84"],
     None, None, 0.898, 0.784),
    ("edge_cube_d0", "docs/simulation.md", "--contact-window 0 10 --out results/edge_cube_d0\n"
     "# 1.80 mm, inside 5 mm at 1.256 s; contact_friction_per_mu 0.995 (breakaway 0.932)",
     [*_EDGE_CUBE_D0, "--contact-window", "0", "10"], 1.80, 1.256, 0.995, 0.932),
    ("edge_goals_lmpc_cylinder", "docs/mpc.md", "--seed 43504155 --duration 8 --out "
     "results/edge_cylinder\n  # e_ss 0.75 mm, inside 5 mm at 1.408 s",
     ["--scenario", "docs/mpc/edge_goals_9158/base_scenario.yaml", "--method", "lmpc",
      "--object", "cylinder", "--mass", "2", "--friction", "0.2", "--goal",
      "-0.016700772115207898", "-0.11883216824898843", "--seed", "43504155", "--duration",
      "8"], 0.75, 1.408),
]


def _flat(text: str) -> str:
    return " ".join(text.split())


#: {numpy_simd: {case id: (text in the doc, e_ss mm, time into 5 mm s[, contact ...])}}:
#: the figures of the cases that end elsewhere where numpy dispatches to these SIMD targets
#: (the docs state them beside the others); every other case ends as its doc says there too.
ELSEWHERE = {"X86_V3": {
    "edge_cube_d0": ("on a CPU without AVX-512 (numpy's X86_V3 paths) 1.10 mm, inside 5 mm at "
                     "1.252 s; contact_friction_per_mu 0.996 (breakaway 0.932)",
                     1.10, 1.252, 0.996, 0.932),
    "edge_goals_lmpc_cylinder": ("on a CPU without AVX-512 (numpy's X86_V3 paths) e_ss "
                                 "0.78 mm, inside 5 mm at 1.408 s", 0.78, 1.408),
}}


def test_the_other_machines_figures_are_for_known_cases():
    ids = {c[0] for c in CASES}
    assert all(set(cases) <= ids for cases in ELSEWHERE.values())


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_a_reproduction_command_prints_what_its_doc_says(case, tmp_path, monkeypatch):
    name, doc, quoted, argv, e_ss_mm, t5_s, *contact = case
    assert _flat(quoted) in _flat((ROOT / doc).read_text()), (doc, quoted)
    for cases in ELSEWHERE.values():
        if name in cases:
            assert _flat(cases[name][0]) in _flat((ROOT / doc).read_text()), (doc, name)
    if name in ELSEWHERE.get(numpy_simd(), {}):
        _, e_ss_mm, t5_s, *contact = ELSEWHERE[numpy_simd()][name]
    core = openblas_core()
    if core != KERNEL:
        pytest.skip(f"numpy's OpenBLAS runs the {core} kernel; these single-episode figures "
                    f"are the {KERNEL} kernel's (one trajectory each)")
    monkeypatch.chdir(ROOT)
    lost = e_ss_mm is None
    assert cli.main(["run", *argv, "--out", str(tmp_path)]) == (1 if lost else 0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    if lost:
        assert summary["status"] == "dropped"
    else:
        assert summary["steady_state_error_m"] * 1e3 == pytest.approx(e_ss_mm, abs=0.005)
    t5 = summary["settling_time_5mm_s"]
    if t5_s is None:
        assert t5 is None or math.isinf(t5)
    else:
        digits = len(str(t5_s).split(".")[1])
        assert t5 == pytest.approx(t5_s, abs=0.5 * 10.0 ** -digits)
    if contact:
        assert summary["contact_friction_per_mu"] == pytest.approx(contact[0], abs=5e-4)
    if len(contact) > 1:
        assert summary["contact_friction_per_mu_breakaway"] == pytest.approx(contact[1],
                                                                             abs=5e-4)
