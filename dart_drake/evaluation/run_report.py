"""`dart-drake run`: one episode, told as it goes, and everything it produced on disk."""

import dataclasses as dc
import math
from pathlib import Path

from pydrake.systems.framework import DiagramBuilder

from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.episode import episode_summary, run_episode
from dart_drake.evaluation.console import EpisodeProgress, describe_run, summary_lines
from dart_drake.evaluation.plots import plot_episode
from dart_drake.evaluation.viewer import MeshcatGoalView, serve_until_interrupted
from dart_drake.files import check_writable, write_json
from dart_drake.scenario import Scenario
from dart_drake.systems.sim_progress import SimulationProgress


def run_and_report(scenario: Scenario, method: str, out_dir: Path, meshcat: bool = False,
                   record: str | None = None, *, keep_serving: bool = False,
                   progress: bool = True, contact_window: tuple[float, float] | None = None,
                   out=print) -> dict:
    """`dart-drake run`: one episode, told as it goes, and everything it produced on disk.

    Prints (through `out`) a start line (method, station, object, goal, duration) and the
    metrics with their units, then a ``wrote`` line per file; a progress bar goes to
    stderr unless `progress` is False. Writes ``episode.npz`` (`EpisodeLog.load` reads
    it), ``summary.json`` (the returned summary) and the plots into `out_dir`, and with
    `record` a self-contained Meshcat HTML replay. Every output location is checked
    before the episode starts. `meshcat` shows the episode live at real time, with the
    camera on the station and a goal marker on the tray; `keep_serving` (implies
    `meshcat`) keeps the server, and the episode's replay, up after it until Ctrl-C.
    The controller sees none of this: the log is the same as `run_episode`'s.
    `contact_window` (t0, t1), s: the summary adds what the simulated contact did while the
    object slid in that window (`SlidingContactFriction`): ``contact_sliding_samples`` and
    ``contact_friction_per_mu``, its tangential force over the object's mu times its normal
    force (1 = Coulomb's law; the model's friction law assumes it), and
    ``contact_breakaway_samples`` and ``contact_friction_per_mu_breakaway``, the same over
    the sliding steps within 0.1 s of the object's last rest (a slide from stiction).

    Raises:
        ConfigError: `out_dir` or `record` is not writable (checked first), or the
            scenario is invalid (`MakeClosedLoop`).
    """
    out_dir = Path(out_dir)
    check_writable(out_dir, "results directory", directory=True)
    check_writable(record, "record file")
    meshcat = meshcat or keep_serving
    mc = None
    if meshcat or record:
        from pydrake.geometry import StartMeshcat
        mc = StartMeshcat()
        if meshcat:
            after = ("it keeps serving afterwards" if keep_serving else
                     "--keep-serving keeps it up afterwards")
            out(f"Meshcat: {mc.web_url()} (open it in a browser; the episode runs at real "
                f"time; {after})")
        mc.StartRecording()
    loop = MakeClosedLoop(scenario, method, meshcat=mc)  # LMPC: ppo_adapter.policy
    out(f"{describe_run(scenario, method)} -> {out_dir}")

    # The closed loop inside a diagram that adds a progress callback beside it (no ports,
    # no state; its period a multiple of the plant step): the loop computes exactly what
    # it would alone.
    dt = scenario.plant_config.time_step
    period = dt * max(1, round(scenario.duration / 100 / dt))
    bar = EpisodeProgress(scenario.duration) if progress else None
    view = None
    if mc is not None:
        view = MeshcatGoalView(mc, loop)
        view.frame_camera()

    def on_progress(t):
        if view is not None:
            view.update(t)
        if bar is not None:
            bar(t)

    builder = DiagramBuilder()
    builder.AddNamedSystem("closed_loop", loop.diagram)
    builder.AddNamedSystem("progress", SimulationProgress(period, on_progress))
    outer = builder.Build()
    outer.set_name(f"{loop.diagram.get_name()}_with_progress")
    contact = None
    if contact_window is not None:
        from dart_drake.evaluation.benchmarks import SlidingContactFriction
        contact = SlidingContactFriction(loop, window=tuple(contact_window))
    log = run_episode(scenario, method, loop=dc.replace(loop, diagram=outer),
                      realtime=bool(meshcat), observer=contact)
    if bar is not None:
        bar.close(log.sim_time_s)
    summary = episode_summary(log)
    summary.update(object=scenario.object.shape, mass=scenario.object.mass,
                   friction=scenario.object.friction, seed=scenario.seed,
                   duration=scenario.duration)
    if contact is not None:
        mu = scenario.object.friction
        per_mu, breakaway = contact.per_mu(mu), contact.per_mu_breakaway(mu)
        summary.update(contact_window_s=[float(t) for t in contact_window],
                       contact_sliding_samples=contact.samples,
                       contact_friction_per_mu=per_mu if math.isfinite(per_mu) else None,
                       contact_breakaway_samples=contact.breakaway_samples,
                       contact_friction_per_mu_breakaway=(
                           breakaway if math.isfinite(breakaway) else None))
    log.save(out_dir / "episode.npz")
    plots = plot_episode(log, out_dir)
    summary["plots"] = [str(p) for p in plots]
    if mc is not None:
        view.record_goals()
        mc.StopRecording()
        mc.PublishRecording()
    if record:
        Path(record).write_text(mc.StaticHtml())
        summary["record"] = str(record)
    files = [out_dir / "episode.npz", out_dir / "summary.json", *plots]
    files += [Path(record)] if record else []
    write_json(out_dir / "summary.json", summary, "results directory")
    for line in summary_lines(summary):
        out(line)
    for f in files:
        out(f"wrote {f}")
    if keep_serving:
        serve_until_interrupted(mc, out)
    return summary
