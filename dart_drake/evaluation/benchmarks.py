"""Benchmarks that print figures (`dart-drake bench ...`). Not tests: they measure."""

import dataclasses as dc
import math
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from dart_drake.grid import grid_object
from dart_drake.names import CONTACT_APPROXIMATIONS
from dart_drake.scenario import ApplyScenarioText, Scenario, ScenarioOverlay


def _timed_updates(system, context, n: int) -> np.ndarray:
    """Wall time (ms) of `n` evaluations of the system's periodic discrete update.

    Each call first fixes the system's input ports (on a copy of `context`) to their
    current values, which invalidates the cached update, so every call really computes it.
    """
    inputs = []
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        inputs.append((port, port.Eval(context).copy()))
    state = context.get_discrete_state()
    context = system.CreateDefaultContext()
    context.SetDiscreteState(state)
    times = np.empty(n)
    for i in range(n):
        for port, value in inputs:
            port.FixValue(context, value)
        start = time.perf_counter()
        system.EvalUniquePeriodicDiscreteUpdate(context)
        times[i] = (time.perf_counter() - start) * 1e3
    return times


def _realtime_factor(diagram, seconds: float, command=(0.0, 0.0)):
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("tilt_command").FixValue(context, list(command))
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    return seconds / (time.perf_counter() - start), simulator


def bench_station(scenario: Scenario, seconds: float = 5.0) -> dict:
    """Real-time factor of both stations holding the tray level (QP at 500 Hz on the
    dual-arm station), and the QP's discrete-update time."""
    from dart_drake.station import MakeTrayStation
    dual = dc.replace(scenario, station="dual_arm")
    diagram = MakeTrayStation(dual)
    rtf, simulator = _realtime_factor(diagram, seconds)
    qp = diagram.GetSubsystemByName("impedance_qp")
    qp_context = qp.GetMyContextFromRoot(simulator.get_context())
    qp_ms = _timed_updates(qp, qp_context, 2000)
    gimbal = MakeTrayStation(dc.replace(scenario, station="gimbal"))
    gimbal_rtf, _ = _realtime_factor(gimbal, seconds)
    return {
        "realtime_factor": rtf,
        "gimbal_realtime_factor": gimbal_rtf,
        "qp_ms_median": float(np.median(qp_ms)),
        "qp_ms_p99": float(np.percentile(qp_ms, 99)),
        "sim_seconds": seconds,
        "object": scenario.object.shape,
    }


#: (shape, mu, pitch command in rad) of `bench_contact`: each pitch exceeds atan(mu), so
#: the object slides along x, accelerating, from the tray's centre.
CONTACT_CASES = (("cube", 0.2, 0.3), ("cube", 0.05, 0.15), ("cylinder", 0.2, 0.3))
#: Contacts of an object resting on the tray (cube: 4 corner spheres; cylinder: 2 wheels).
RESTING_CONTACTS = {"cube": 4, "cylinder": 2, "sphere": 1}


def contact_force_on(results, body_index) -> np.ndarray:
    """The sum of the point contacts' forces on body `body_index` (in W, N), from a
    plant's ContactResults."""
    force = np.zeros(3)
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        force += (1.0 if info.bodyB_index() == body_index else -1.0) * info.contact_force()
    return force


def sliding_contact(scenario: Scenario, pitch: float, seconds: float = 1.2,
                    min_speed: float = 0.1, max_distance: float = 0.12) -> dict:
    """The object sliding down the gimbal's tray under a constant pitch command.

    Per sample while it slides at >= `min_speed` within `max_distance` of the centre:
    ``contacts`` (point pairs), ``normal`` and ``braking`` (the tray's force on it in T
    along the tray's normal and against the object's velocity, N), ``weight`` (the normal
    component of its weight, N); ``states``: X in the tray frame at every sample (until it
    leaves `max_distance`), and ``period``. Coulomb's law holds braking = mu normal with
    every contact kept.
    """
    from dart_drake.station import MakeTrayStation
    from dart_drake.systems.object_state import object_state_in_tray
    diagram = MakeTrayStation(dc.replace(scenario, station="gimbal"))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("tilt_command").FixValue(context, [0.0, pitch])
    object_index = diagram.GetSubsystemByName("plant").GetBodyByName("object").index()
    ports = [diagram.GetOutputPort(name) for name in (
        "tray_pose", "tray_spatial_velocity", "object_pose", "object_spatial_velocity")]
    period = scenario.plant_config.time_step
    rows, states = [], []
    for k in range(1, int(round(seconds / period)) + 1):
        simulator.AdvanceTo(k * period)
        X = object_state_in_tray(*(port.Eval(context) for port in ports))
        states.append(X)
        if math.hypot(X[0], X[1]) > max_distance:
            break
        if math.hypot(X[2], X[3]) < min_speed:
            continue
        results = diagram.GetOutputPort("contact_results").Eval(context)
        force = contact_force_on(results, object_index)
        f_T = ports[0].Eval(context).rotation().inverse() @ force
        weight = scenario.object.mass * 9.81 * math.cos(X[4]) * math.cos(X[5])
        braking = -(f_T[0] * X[2] + f_T[1] * X[3]) / math.hypot(X[2], X[3])
        rows.append((results.num_point_pair_contacts(), f_T[2], braking, weight))
    rows = np.array(rows).reshape(-1, 4)
    return {"contacts": rows[:, 0], "normal": rows[:, 1], "braking": rows[:, 2],
            "weight": rows[:, 3], "states": np.array(states), "period": period}


def identified_friction(scenario: Scenario, states, period: float,
                        min_speed: float = 0.1) -> float:
    """The least-squares mu of the friction identifier's sliding regression
    (`friction_rls.friction_samples`) over a state trajectory: what RMPC reads from it."""
    from dart_drake.controllers import nominal_model_config
    from dart_drake.dynamics.physics import PhysicsObjectTrayModel
    from dart_drake.systems.friction_rls import friction_samples
    from dart_drake.systems.rls import servo_command_for_measured_acceleration
    model = PhysicsObjectTrayModel(nominal_model_config(scenario, "pmpc"))
    samples = []
    for X_prev, X in zip(states[:-1], states[1:]):
        u_used = servo_command_for_measured_acceleration(model, X_prev, X, period)
        samples += friction_samples(model, X_prev, X, u_used, period, min_speed)
    if not samples:
        return math.nan
    phi, target = np.array(samples).T
    return float(phi @ target / (phi @ phi))


def bench_contact(scenario: Scenario, approximations=CONTACT_APPROXIMATIONS,
                  cases=CONTACT_CASES) -> dict:
    """Each discrete contact approximation's friction on a sliding object (gimbal, constant
    pitch, `sliding_contact`), per case ``{approximation}_{shape}_mu{100 mu:03d}``:
    ``sliding_samples``; ``contact_lost_fraction``, of those samples with fewer contacts than
    at rest, and ``airborne_fraction``, with none; ``normal_per_weight``, sum f_n over the
    sum of the weight's normal component; ``friction_per_mu``, the braking force's sum over
    mu sum f_n (1 = Coulomb's law);
    ``identified_per_mu``, the identifier's least-squares mu from the motion alone / mu."""
    result = {}
    for approximation in approximations:
        for shape, mu, pitch in cases:
            case = ApplyScenarioText(scenario, ScenarioOverlay({
                "station": "gimbal",
                "plant_config": {"discrete_contact_approximation": approximation}}),
                where="bench contact")
            case.object = grid_object(scenario.object, shape, scenario.object.mass, mu)
            case.validate()
            run = sliding_contact(case, pitch)
            key = f"{approximation}_{shape}_mu{round(100 * mu):03d}"
            n = len(run["contacts"])
            normal = float(np.sum(run["normal"]))
            result[f"{key}_sliding_samples"] = n
            result[f"{key}_contact_lost_fraction"] = (
                float(np.mean(run["contacts"] < RESTING_CONTACTS[shape])) if n else math.nan)
            result[f"{key}_airborne_fraction"] = (
                float(np.mean(run["contacts"] == 0)) if n else math.nan)
            result[f"{key}_normal_per_weight"] = (
                normal / float(np.sum(run["weight"])) if n else math.nan)
            result[f"{key}_friction_per_mu"] = (
                float(np.sum(run["braking"])) / (mu * normal) if normal > 0 else math.nan)
            result[f"{key}_identified_per_mu"] = identified_friction(
                case, run["states"], run["period"]) / mu
    result["time_step"] = scenario.plant_config.time_step
    return result




class SlidingContactFriction:
    """An episode observer (`run_episode`'s ``observer``): over the steps where the contact
    slips at >= `min_speed` (the cube's speed on the tray; the cylinder's along its axis,
    since rolling across does not slip), the sums of the contact's normal force and of the
    magnitude of its tangential force, both in T from the plant's contact results (N).
    ``per_mu(mu)`` is their ratio over mu: 1 when the simulated contact obeys Coulomb's
    law with the configured mu. ``window`` (t0, t1) in s: only the steps in it count.

    The same sums over the slipping steps within `breakaway_age` s of the object's last
    rest (slip speed below `rest_speed`, seen at any step, in the window or not) give
    ``per_mu_breakaway(mu)``: the braking of a slide that starts from stiction, which the
    end game's pulses make (docs/mpc.md, "The end game's slide on the simulated contact").
    """

    def __init__(self, loop, min_speed: float = 0.03,
                 window: tuple[float, float] | None = None, rest_speed: float = 5e-3,
                 breakaway_age: float = 0.1):
        from dart_drake.systems.object_state import object_state_in_tray
        self._state = object_state_in_tray
        self._station = loop.station
        self._ports = [loop.station.GetOutputPort(name) for name in (
            "tray_pose", "tray_spatial_velocity", "object_pose", "object_spatial_velocity")]
        self._contacts = loop.station.GetOutputPort("contact_results")
        self._object = loop.station_info.object_body.index()
        self._cylinder = loop.scenario.object.shape == "cylinder"
        self._min_speed = min_speed
        self._window = window
        self._rest_speed = rest_speed
        self._breakaway_age = breakaway_age
        self._rest_time = 0.0  # the object starts at rest
        self.normal = self.tangential = 0.0
        self.samples = 0
        self.breakaway_normal = self.breakaway_tangential = 0.0
        self.breakaway_samples = 0

    def __call__(self, root_context) -> None:
        t = root_context.get_time()
        context = self._station.GetMyContextFromRoot(root_context)
        X_WT, *others = (port.Eval(context) for port in self._ports)
        X = self._state(X_WT, *others)
        speed = abs(X[2]) if self._cylinder else math.hypot(X[2], X[3])
        if speed < self._rest_speed:
            self._rest_time = t
        if self._window is not None and not (self._window[0] <= t <= self._window[1]):
            return
        if speed < self._min_speed:
            return
        results = self._contacts.Eval(context)
        force = contact_force_on(results, self._object)
        f_T = X_WT.rotation().inverse() @ force
        normal, tangential = f_T[2], math.hypot(f_T[0], f_T[1])
        self.normal += normal
        self.tangential += tangential
        self.samples += 1
        if t - self._rest_time <= self._breakaway_age:
            self.breakaway_normal += normal
            self.breakaway_tangential += tangential
            self.breakaway_samples += 1

    def per_mu(self, mu: float) -> float:
        return float(self.tangential / (mu * self.normal)) if self.normal > 0 else math.nan

    def per_mu_breakaway(self, mu: float) -> float:
        return (float(self.breakaway_tangential / (mu * self.breakaway_normal))
                if self.breakaway_normal > 0 else math.nan)


#: `bench_identifier`'s grid: the shapes friction enters, the paper's masses and frictions.
IDENTIFIER_CASES = tuple((shape, mass, mu) for shape in ("cube", "cylinder")
                         for mass in (1.0, 2.0) for mu in (0.05, 0.1, 0.2))


def bench_identifier(scenario: Scenario, goals: int = 2, seed: int = 9411,
                     seconds: float = 5.0, cases=IDENTIFIER_CASES) -> dict:
    """The friction identifier's reading in RMPC's closed loop, with and without the tray's
    own acceleration (``friction_rls.tray_acceleration``), from the nominal mu of the
    paper's protocol, beside what the simulated contact did.

    Per case and goal (the sweep's goals of `seed`), one RMPC episode of `seconds` per
    setting; per setting (``on``, ``off``), over the episodes kept on the tray
    (``..._kept``): ``..._estimate_mean_relative_error``, the mean of mu_hat / mu - 1 at
    the end, ``..._estimate_max_abs_relative_error``, and the fractions of episodes whose
    estimate (``..._estimate_within_25pct``) and planned mu (mu_hat less the caution,
    ``..._planned_within_25pct``) end within 25 % of mu (issue 17's identification bound);
    ``..._contact_friction_per_mu``, the contact's tangential force over mu times its
    normal force while it slipped (`SlidingContactFriction`, pooled),
    ``..._contact_friction_per_mu_breakaway``, the same over the slides' first 0.1 s from
    rest, and
    ``..._estimate_per_contact_mean_relative_error``, the mean of mu_hat over each
    episode's contact friction (tangential / normal), less 1: what the identifier read
    against what the simulated world did.
    """
    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.episode import run_episode
    from dart_drake.evaluation.report import IDENTIFICATION_TOLERANCE
    from dart_drake.evaluation.sweep import sample_sweep_goal
    from dart_drake.systems.friction_rls import DIAGNOSTIC_NAMES
    est_col = DIAGNOSTIC_NAMES.index("mu_estimate")
    plan_col = DIAGNOSTIC_NAMES.index("mu_planned")
    rows = {"on": [], "off": []}
    contact = {"on": [0.0, 0.0, 0.0, 0.0], "off": [0.0, 0.0, 0.0, 0.0]}
    for shape, mass, mu in cases:
        for index in range(goals):
            goal, episode_seed = sample_sweep_goal(seed, shape, mass, mu, index)
            for setting in rows:
                case = ApplyScenarioText(scenario, ScenarioOverlay({
                    "duration": seconds, "model": {"protocol": "paper"},
                    "friction_rls": {"enabled": True,
                                     "tray_acceleration": setting == "on"}}),
                    where="bench identifier")
                case.object = grid_object(scenario.object, shape, mass, mu)
                case.goal, case.seed = list(goal), episode_seed
                case.validate()
                loop = MakeClosedLoop(case, "rmpc")
                friction = SlidingContactFriction(loop)
                log = run_episode(case, "rmpc", loop=loop, observer=friction)
                if log.status != "ok" or len(log.identifier) == 0:
                    continue
                estimate = log.identifier[-1, est_col]
                rows[setting].append((estimate / mu - 1.0,
                                      log.identifier[-1, plan_col] / mu - 1.0,
                                      estimate / (mu * friction.per_mu(mu)) - 1.0))
                contact[setting][0] += friction.tangential
                contact[setting][1] += mu * friction.normal
                contact[setting][2] += friction.breakaway_tangential
                contact[setting][3] += mu * friction.breakaway_normal
    result = {"episodes_per_setting": len(cases) * goals, "seconds": seconds,
              "goal_seed": seed}
    for setting, values in rows.items():
        errors = np.array(values, dtype=float).reshape(-1, 3)
        result[f"{setting}_kept"] = len(errors)
        if not len(errors):
            continue
        within = np.abs(errors) <= IDENTIFICATION_TOLERANCE
        result[f"{setting}_estimate_mean_relative_error"] = float(errors[:, 0].mean())
        result[f"{setting}_estimate_max_abs_relative_error"] = float(np.abs(errors[:, 0]).max())
        result[f"{setting}_estimate_within_25pct"] = float(within[:, 0].mean())
        result[f"{setting}_planned_within_25pct"] = float(within[:, 1].mean())
        tangential, mu_normal, breakaway_tangential, breakaway_mu_normal = contact[setting]
        result[f"{setting}_contact_friction_per_mu"] = (
            float(tangential / mu_normal) if mu_normal > 0 else math.nan)
        result[f"{setting}_contact_friction_per_mu_breakaway"] = (
            float(breakaway_tangential / breakaway_mu_normal) if breakaway_mu_normal > 0
            else math.nan)
        result[f"{setting}_estimate_per_contact_mean_relative_error"] = float(
            np.nanmean(errors[:, 2]))
    return result


#: `bench_mpc`'s start-up: the solves of the episode's first second (the cold start and the
#: transient as the object breaks away) are left out of the ``*_after_start`` figures.
START_SECONDS = 1.0


def solve_time_figures(t, solves_ms, start: float = START_SECONDS) -> dict:
    """``drake_ms_p99_after_start`` and ``drake_ms_max_after_start``: the solve times (ms)
    of the solves at ``t >= start`` (s from the episode's start), nan if there are none.
    On the dual-arm episode the slowest solves are the first (a cold start of ~120 model
    evaluations, then ~20 as the object breaks away): a robot would solve the first plan
    before it moves, and these figures show the steady operation after that."""
    t, solves_ms = np.asarray(t, float), np.asarray(solves_ms, float)
    later = solves_ms[t >= start - 1e-9]
    return {"drake_ms_p99_after_start": float(np.percentile(later, 99)) if later.size
            else float("nan"),
            "drake_ms_max_after_start": float(np.max(later)) if later.size else float("nan")}


def bench_mpc(scenario: Scenario, seconds: float = 5.0, method: str = "pmpc",
              max_states: int = 100, casadi: bool = True) -> dict:
    """MPC solve times inside a closed-loop episode, the loop's real-time factor, the plans'
    distance from the optimum, and the same program in CasADi + Ipopt on the same states.

    Keys: ``drake_ms_median``, ``drake_ms_p99``, ``drake_ms_max`` (the episode's own
    ``drake_solves`` solves, wall ms), ``drake_ms_*_after_start`` (those after its first
    second, `solve_time_figures`), ``drake_evaluations_*`` (their objective
    evaluations: the machine-independent part of their cost),
    ``mpc_limit_stops`` (its solves that stopped at Ipopt's iteration or time limit),
    ``loop_realtime_factor`` (simulated / wall seconds of the whole closed loop), and from
    `mpc_plan_quality` (its first ``max_states`` solve instants replayed) the cost gaps
    and, with CasADi installed and ``casadi``, each CasADi configuration's figures. An
    episode shorter than a few seconds measures mostly the expensive first solves.
    """
    from dart_drake.episode import episode_summary, run_episode
    s = dc.replace(scenario, duration=seconds)
    log = run_episode(s, method)
    summary = episode_summary(log)
    from dart_drake.systems.mpc import status_index
    counts = log.mpc_status[:, status_index("num_solves")]
    first = np.r_[True, np.diff(counts) > 0] & (counts > 0)
    solves_ms = log.mpc_status[first, status_index("solve_time_ms")]
    evaluations = log.mpc_status[first, status_index("evaluations")]
    result = {
        "method": method,
        "station": s.station,
        "drake_ms_median": summary["mpc_solve_ms_median"],
        "drake_ms_p99": summary["mpc_solve_ms_p99"],
        "drake_ms_max": float(np.max(solves_ms)),
        "drake_solves": int(first.sum()),
        **solve_time_figures(log.t[first] - log.t[0], solves_ms),
        # Machine-independent: model evaluations (rollout with sensitivities) per solve.
        "drake_evaluations_median": float(np.median(evaluations)),
        "drake_evaluations_p99": float(np.percentile(evaluations, 99)),
        "drake_evaluations_max": float(np.max(evaluations)),
        "mpc_limit_stops": summary.get("mpc_limit_stops"),
        "loop_realtime_factor": summary["realtime_factor"],
        "sim_seconds": seconds,
    }
    result.update(mpc_plan_quality(s, log, method, max_states, casadi))
    if method == "rmpc":
        result.update(_bench_rls_updates(s, log))
    if method != "pmpc":
        # The same loop with the physics model, in the same process, for comparison.
        pmpc = episode_summary(run_episode(s, "pmpc"))
        result["pmpc_drake_ms_median"] = pmpc["mpc_solve_ms_median"]
        result["pmpc_loop_realtime_factor"] = pmpc["realtime_factor"]
        result["loop_realtime_factor_vs_pmpc"] = (
            result["loop_realtime_factor"] / pmpc["realtime_factor"])
    return result


#: The CasADi configurations `mpc_plan_quality` runs: (name, Hessian, linear solver, tight).
#: "mpc" options are the MPC's own (tolerances, iteration cap); "tight" are
#: `casadi_mpc.TIGHT_OPTIONS`. exact_mumps_tight is what a CasADi user would run for the
#: best plan; lbfgs_spral_mpc is Drake's algorithm (quasi-Newton, SPRAL, the MPC's
#: tolerances) without the preconditioning.
CASADI_CONFIGS = (
    ("casadi_exact_spral_mpc", "exact", "spral", False),
    ("casadi_exact_mumps_mpc", "exact", "mumps", False),
    ("casadi_exact_mumps_tight", "exact", "mumps", True),
    ("casadi_lbfgs_spral_mpc", "limited-memory", "spral", False),
    ("casadi_lbfgs_mumps_tight", "limited-memory", "mumps", True),
)


def cost_gaps(costs, reference) -> np.ndarray:
    """Relative excess (J - J_ref) / J_ref of each cost over its reference (nan where a
    cost is missing, i.e. its solve failed)."""
    costs, reference = np.asarray(costs, float), np.asarray(reference, float)
    return (costs - reference) / reference


def mpc_plan_quality(scenario: Scenario, log, method: str = "pmpc", max_states: int = 100,
                     casadi: bool = True) -> dict:
    """Replays the MPC's solves at the first ``max_states`` solve instants of an episode
    and measures how far its plans are from the optimum, and what CasADi takes.

    Each instant (state, goal, parameters, previous command from the log) is solved as in
    the loop, warm-started from the previous replayed plan shifted by one period (the first,
    cold, instant only seeds the chain). The reference cost J_ref of an instant is the
    lowest cost any solver reached there, including a tight Drake solve of the full
    program (every input row, ``constraint_screening`` 0) from the MPC's plan and the
    tight CasADi configurations; ``cost_gap_*`` are (J - J_ref) / J_ref of the
    MPC's own plans. Every CasADi configuration (`CASADI_CONFIGS`) starts from the MPC's
    start point of the instant. For every solver alike, a solve that stopped at its
    iteration or time limit gives a plan (the better of its result and its start point, the
    MPC's rule; ``drake_replay_limit_stops`` counts the MPC's), and one that failed
    otherwise counts as a failure, its cost left out of the gaps.
    """
    from pydrake.solvers import IpoptSolver, SolverOptions

    from dart_drake.controllers import MakeMpcModel, MakeMpcPlanModel, mpc_config
    from dart_drake.evaluation import casadi_mpc
    from dart_drake.systems.mpc import TrayTiltMpc, status_index
    model = MakeMpcPlanModel(scenario, MakeMpcModel(scenario, method))
    mpc = TrayTiltMpc(model, mpc_config(scenario))
    # The reference solves the full program: every input row (no screening).
    full = TrayTiltMpc(model, dc.replace(mpc_config(scenario), constraint_screening=0.0))
    # The same MPC on the other rollout backend, solving the same instants from the same
    # starts: the backends' times side by side (in this process).
    other = "numpy" if mpc.config.rollout_backend == "numba" else "numba"
    twin = TrayTiltMpc(model, dc.replace(mpc_config(scenario), rollout_backend=other))
    model_ms = {"drake": [], f"drake_{other}": []}
    shift = max(1, int(round(mpc.config.resolved_period() / mpc.config.time_step)))
    tight = SolverOptions()
    for key, value in {**mpc.ipopt_option_values(), **casadi_mpc.TIGHT_OPTIONS,
                       "limited_memory_max_history": 2 * mpc.horizon}.items():
        tight.SetOption(IpoptSolver.id(), key, value)
    programs = {}
    if casadi:
        try:
            casadi_mpc._casadi()
        except ImportError:
            programs = None
        else:
            programs = {name: casadi_mpc.CasadiMpc(
                mpc, casadi_mpc.casadi_ipopt_options(mpc, solver, tight_options), hessian)
                for name, hessian, solver, tight_options in CASADI_CONFIGS}
    counts = log.mpc_status[:, status_index("num_solves")]
    picks = np.nonzero(np.r_[True, np.diff(counts) > 0] & (counts > 0))[0][:max_states]
    goals = log.goal_per_sample
    rows = []
    previous = None
    limit_stops = 0
    for i in picks:
        X0, goal = log.object_state[i], goals[i]
        u_prev = log.u[i - 1] if i > 0 else np.zeros(2)
        params = log.parameters[i] if log.parameters.size else None
        guess = None if previous is None else mpc.shifted_guess(previous, shift)
        sol = mpc.solve(X0, goal, params, u_prev, initial_guess=guess)
        previous = sol.decision_variables if (sol.success or sol.stopped_by_limit) else None
        if guess is None:
            continue
        limit_stops += int(sol.stopped_by_limit)
        row = {"drake": (sol.cost if sol.success else math.nan, sol.solve_time_ms)}
        twin_sol = twin.solve(X0, goal, params, u_prev, initial_guess=guess)
        row[f"drake_{other}"] = (twin_sol.cost if twin_sol.success else math.nan,
                                 twin_sol.solve_time_ms)
        for name, solution in (("drake", sol), (f"drake_{other}", twin_sol)):
            model_ms[name].append(solution.model_ms / max(solution.evaluations, 1))
        ref = full.solve(X0, goal, params, u_prev, initial_guess=sol.decision_variables,
                         options=tight)
        row["drake_tight"] = (ref.cost if ref.success else math.nan, ref.solve_time_ms)
        start_cost = mpc.objective(mpc.feasible_commands(guess, u_prev))
        for name, program in (programs or {}).items():
            U, usable, ms = program.solve(X0, goal, params, u_prev, guess)
            U = mpc.feasible_commands(U, u_prev)
            # The MPC's own rule: never a plan worse than the start point.
            row[name] = (min(mpc.objective(U), start_cost) if usable else math.nan, ms)
        rows.append(row)
    if not rows:
        return {"compared_states": 0}
    names = list(rows[0])
    cost = {n: np.array([r[n][0] for r in rows]) for n in names}
    ms = {n: np.array([r[n][1] for r in rows]) for n in names}
    reference = np.nanmin(np.vstack(list(cost.values())), axis=0)
    result = {"compared_states": len(rows)}

    def figures(prefix, name):
        gaps = cost_gaps(cost[name], reference)
        ok = np.isfinite(gaps)
        return {f"{prefix}_ms_median": float(np.median(ms[name])),
                f"{prefix}_ms_p99": float(np.percentile(ms[name], 99)),
                f"{prefix}_failures": int(np.sum(~ok)),
                f"{prefix}_cost_gap_median": float(np.median(gaps[ok])) if ok.any() else None,
                f"{prefix}_cost_gap_p90": float(np.percentile(gaps[ok], 90))
                if ok.any() else None}

    mine = figures("drake_replay", "drake")
    result.update(mine)
    result["drake_replay_limit_stops"] = limit_stops
    result["cost_gap_median"] = mine["drake_replay_cost_gap_median"]
    result["cost_gap_p90"] = mine["drake_replay_cost_gap_p90"]
    result.update(figures("drake_tight", "drake_tight"))
    result.update(figures(f"drake_{other}", f"drake_{other}"))
    result["rollout_backend"] = mpc.config.rollout_backend
    for name, values in model_ms.items():
        prefix = "drake_replay" if name == "drake" else name
        result[f"{prefix}_model_ms_per_evaluation"] = float(np.median(values))
    result[f"ratio_drake_replay_to_drake_{other}"] = float(
        np.median(ms["drake"]) / np.median(ms[f"drake_{other}"]))
    if programs is None:
        result["casadi"] = "not installed"
    for name in programs or {}:
        result.update(figures(name, name))
        result[f"ratio_drake_replay_to_{name}"] = float(
            np.median(ms["drake"]) / np.median(ms[name]))
    return result


def _bench_rls_updates(scenario: Scenario, log, samples: int = 2000) -> dict:
    """RLS step time: the `RlsEstimator`'s discrete update replayed on the episode's
    logged states (consecutive pairs, so every update differences real data and runs the
    excitation gate and covariance guards as in the loop)."""
    from dart_drake.controllers import MakeMpcModel, rls_config
    from dart_drake.systems.rls import RlsEstimator
    rls = RlsEstimator(MakeMpcModel(scenario, "rmpc"), rls_config(scenario))
    context = rls.CreateDefaultContext()
    X, u = log.object_state, log.u
    n = min(samples, len(X))
    times = np.empty(n)
    for k in range(n):
        rls.GetInputPort("object_state").FixValue(context, X[k])
        rls.GetInputPort("tilt_command").FixValue(context, u[k])
        start = time.perf_counter()
        update = rls.EvalUniquePeriodicDiscreteUpdate(context)
        times[k] = (time.perf_counter() - start) * 1e6
        context.SetDiscreteState(update)
    return {"rls_update_us_median": float(np.median(times)),
            "rls_update_us_p99": float(np.percentile(times, 99)),
            "rls_updates_timed": int(n)}
