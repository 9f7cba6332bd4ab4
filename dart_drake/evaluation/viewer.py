"""What `dart-drake run` adds to a Meshcat view: a camera framing the station, a goal
marker on the tray, and a server that stays up after the episode.

The marker lives under the tray body's path in the visualizer's tree, so it tilts with the
tray in the live view and in a recording; a goal sequence moves it at each goal's time.
"""

import signal
import sys
import time

import numpy as np
from pydrake.geometry import Cylinder, Rgba
from pydrake.math import RigidTransform

from dart_drake.metrics import SUCCESS_RADIUS

# (camera, target) in the world, m, with a 45 degree field of view: the two arms and the
# tray, or the gimbal's tray alone, filling most of a 16:10 browser window.
CAMERA_POSES = {
    "dual_arm": ([0.0, -1.35, 1.15], [0.0, 0.0, 0.42]),
    "gimbal": ([0.0, -0.46, 0.72], [0.0, 0.0, 0.35]),
}
CAMERA_FOV_DEG = 45.0
_GOAL_COLOR = Rgba(0.1, 0.45, 0.95, 0.85)  # blue: apart from every object and the tray
_POLE_HEIGHT = 0.10  # m: above the 5 cm objects, so the goal shows once one covers it.


def goal_at(scenario, t: float) -> list:
    """The goal p_TO in force at time `t` (s): ``goal``, then each ``goals`` row from
    its time on (as `GoalSchedule` feeds the MPC)."""
    goal = list(scenario.goal)
    for row in scenario.goals:
        if row[0] <= t:
            goal = list(row[1:])
    return goal


class MeshcatGoalView:
    """The camera and the goal marker of one episode in `meshcat`.

    Call `frame_camera` before the episode, `update(t)` from the simulation (the first
    call adds the marker, after the visualizer has built its scene), and `record_goals`
    before publishing a recording.
    """

    def __init__(self, meshcat, loop):
        self.meshcat = meshcat
        self.scenario = loop.scenario
        info = loop.station_info
        body = info.tray_body
        instance = info.plant.GetModelInstanceName(body.model_instance())
        self.path = f"/drake/visualizer/{instance}/{body.name()}/goal"
        self._shown = None

    def frame_camera(self) -> None:
        camera, target = CAMERA_POSES[self.scenario.station]
        self.meshcat.SetProperty("/Cameras/default/rotated/<object>", "fov", CAMERA_FOV_DEG)
        self.meshcat.SetCameraPose(np.asarray(camera, float), np.asarray(target, float))
        # The world axes would cross the tray's centre; the grid stays for the floor.
        self.meshcat.SetProperty("/Axes", "visible", False)

    def _X_TG(self, goal) -> RigidTransform:
        """The marker's pose in the tray frame: on the tray's top surface at the goal."""
        return RigidTransform([goal[0], goal[1], self.scenario.tray.top_height()])

    def _add(self) -> None:
        disc_height = 0.001
        self.meshcat.SetObject(f"{self.path}/disc", Cylinder(SUCCESS_RADIUS, disc_height),
                               _GOAL_COLOR)
        self.meshcat.SetTransform(f"{self.path}/disc",
                                  RigidTransform([0.0, 0.0, disc_height / 2]))
        self.meshcat.SetObject(f"{self.path}/pole", Cylinder(0.0015, _POLE_HEIGHT),
                               _GOAL_COLOR)
        self.meshcat.SetTransform(f"{self.path}/pole",
                                  RigidTransform([0.0, 0.0, _POLE_HEIGHT / 2]))

    def update(self, t: float) -> None:
        goal = goal_at(self.scenario, t)
        if self._shown is None:
            self._add()
        if goal != self._shown:
            self.meshcat.SetTransform(self.path, self._X_TG(goal))
            self._shown = goal

    def record_goals(self) -> None:
        """Adds the marker's moves to the recording (each goal from its time on)."""
        animation = self.meshcat.get_mutable_recording()
        fps = animation.frames_per_second()
        animation.SetTransform(0, self.path, self._X_TG(goal_at(self.scenario, 0.0)))
        previous = goal_at(self.scenario, 0.0)
        for row in self.scenario.goals:
            frame = round(row[0] * fps)
            if frame > 0:  # Hold the previous goal up to the change, then jump.
                animation.SetTransform(frame - 1, self.path, self._X_TG(previous))
            animation.SetTransform(frame, self.path, self._X_TG(row[1:]))
            previous = list(row[1:])


def serve_until_interrupted(meshcat, out=print) -> None:
    """Keeps the process (and so `meshcat`'s server) alive until Ctrl-C."""
    import threading
    if threading.current_thread() is threading.main_thread():
        # The line below invites Ctrl-C: honour it even when the parent started this
        # process with SIGINT ignored or blocked (both are inherited across exec).
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    try:  # From before the line that invites Ctrl-C, so that no Ctrl-C escapes.
        out(f"Meshcat keeps serving at {meshcat.web_url()} (the episode replays from its "
            f"Animations panel); press Ctrl-C to exit")
        sys.stdout.flush()  # A pipe (a script waiting for this line) sees it now.
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        out("Meshcat closed")
