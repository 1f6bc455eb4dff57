"""The UR7e follower's hardware boundary for LeRobot's own `record()` / `rollout()` run in this process.

`RTDEControlInterface` uploads URScript to the controller and cannot be faked on a socket, so LeRobot's entry
points run in the test process (not as CLIs) and everything else is real:

* state: ur_rtde's real `RTDEReceiveInterface` reads a `FakeRTDEServer` (its own process, RTDE v2 on
  127.x.y.z:30004, `tests/robots/ur7e/fake_rtde_server.py`);
* commands: `rtde_control.RTDEControlInterface`, the class the follower's driver instantiates at connect
  (`driver._rtde_control_factory` looks it up on the `rtde_control` module), is replaced for the rig's
  lifetime by `create_autospec(RTDEControlInterface)`; each connect gets a fresh autospec instance
  (`rig.controls`);
* gripper: a `FakeRobotiq` (the URCap's ASCII protocol on a TCP port, a thread here);
* camera: `affordtraj_realsense` playing a synthetic D455 `.bag` (`a1_scene.write_scene_recording`).

`in_process()` undoes what LeRobot's entry points do to a process that outlives them: `init_logging()` clears
the root logger's handlers (pytest's log capture among them), `rollout()` installs its own SIGINT / SIGTERM /
SIGHUP / SIGQUIT handlers.
"""

import contextlib
import datetime
import json
import logging
import multiprocessing
import re
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self
from unittest import mock

import numpy as np
import rtde_control

from lerobot_affordtraj.cameras import RealSenseRGBDCameraConfig
from lerobot_affordtraj.robots.affordtraj_ur7e import AffordTrajUR7eConfig
from lerobot_affordtraj.robots.affordtraj_ur7e.config_affordtraj_ur7e import GRIPPER_NAME, JOINT_NAMES
from lerobot_affordtraj.robots.affordtraj_ur7e.kinematics import forward_kinematics

from ..robots.ur7e.fake_robotiq import FakeRobotiq  # the follower's own fakes
from ..robots.ur7e.fake_rtde_server import FakeRTDEServer

#: The real class (the rig replaces the module attribute with an autospec of it).
RTDEControlInterface = rtde_control.RTDEControlInterface
TASK = "pick up the red cube"
FPS = 10
#: Joints whose flange sits 9.5 cm above the centre of the scene's cube (`a1_scene.CUBE_CENTER`), tool down.
Q0 = (2.886, -1.231, 2.299, -2.639, -1.571, 0.0)
#: Per-step joint cap of `robot_config()`: max_joint_velocity 0.5 rad/s at the 10 Hz control rate.
STEP = 0.05
#: `robot_config()`'s elbow upper limit, just above Q0: scripted and policy targets beyond it are clamped.
ELBOW_UPPER = Q0[2] + 0.02
SERVO_PERIOD = 1.0 / FPS
LEROBOT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


@contextlib.contextmanager
def in_process():
    """Run LeRobot's `record()` / `rollout()` inside the test: keep pytest's
    logging, restore signal handlers."""
    from lerobot.scripts import lerobot_record, lerobot_rollout

    handlers = {sig: signal.getsignal(sig) for sig in LEROBOT_SIGNALS}
    try:
        with (
            mock.patch.object(lerobot_record, "init_logging", lambda *a, **k: None),
            mock.patch.object(lerobot_rollout, "init_logging", lambda *a, **k: None),
        ):
            yield
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def new_control():
    """An autospec of one `RTDEControlInterface` answering like a controller that accepts every command."""
    control = mock.create_autospec(RTDEControlInterface, instance=True)
    for name in ("servoJ", "servoStop", "setWatchdog", "kickWatchdog", "stopScript"):
        getattr(control, name).return_value = True
    control.initPeriod.return_value = datetime.timedelta(seconds=42.0)  # ur_rtde returns a steady-clock time
    return control


class EpisodeWatch(logging.Handler):
    """The episode LeRobot is recording, from the `log_say("Recording episode <n>")` announcements of
    `record()` and of the episodic rollout (root logger; `watch_episodes()` installs it)."""

    PATTERN = re.compile(r"Recording episode (\d+)")

    def __init__(self):
        super().__init__(logging.INFO)
        self.episode: int | None = None

    def emit(self, record: logging.LogRecord) -> None:
        match = self.PATTERN.fullmatch(record.getMessage())
        if match:
            self.episode = int(match.group(1))


@contextlib.contextmanager
def watch_episodes():
    """An `EpisodeWatch` on the root logger (let through at INFO) for the duration of the block."""
    root = logging.getLogger()
    watch, level = EpisodeWatch(), root.level
    root.addHandler(watch)
    if root.getEffectiveLevel() > logging.INFO:
        root.setLevel(logging.INFO)
    try:
        yield watch
    finally:
        root.removeHandler(watch)
        root.setLevel(level)


def at_servo_j(watch: EpisodeWatch, episode: int, count: int, action):
    """An `on_servo_j` hook that runs `action()` once, in the `count`-th servoJ (1, 2, ...) of episode
    `episode` (0-based, as LeRobot announces it); `hook.fired` tells whether it did."""
    seen = []

    def hook(control, q):
        if watch.episode == episode:
            seen.append(q)
            if len(seen) == count:
                hook.fired = True
                action()

    hook.fired = False
    return hook


@dataclass
class UR7eRig:
    """Fake UR controller (RTDE state), fake Robotiq gripper and the control-interface autospec (module doc).

    Attributes:
        rtde: The fake controller process; `rtde.host` is the robot's IP.
        gripper: The fake Robotiq URCap server.
        controls: One `RTDEControlInterface` autospec per connect, in order.
        control_class: The autospec that replaces the class (its calls: host, frequency, flags).
        on_servo_j: Optional hook `(control, q)` called in every servoJ (a fault a test injects mid-episode).
        servo_times: Wall-clock time (`time.time()`, as log records) of every servoJ, all connects together.
        stop_times: The same for every servoStop.
    """

    q0: tuple = Q0
    rtde: FakeRTDEServer | None = None
    gripper: FakeRobotiq | None = None
    controls: list = field(default_factory=list)
    control_class: object = None
    on_servo_j: object = None
    servo_times: list = field(default_factory=list)
    stop_times: list = field(default_factory=list)

    def __enter__(self) -> Self:
        self._stack = contextlib.ExitStack()
        try:
            self.rtde = self._stack.enter_context(FakeRTDEServer(q0=self.q0))
            self.gripper = self._stack.enter_context(FakeRobotiq(active=True, position=0))
            self.control_class = mock.create_autospec(RTDEControlInterface)
            self.control_class.side_effect = self._connect_control
            self._stack.enter_context(
                mock.patch.object(rtde_control, "RTDEControlInterface", self.control_class)
            )
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    def _connect_control(self, *args):
        control = new_control()

        def servo_j(q, *rest):
            self.servo_times.append(time.time())
            if self.on_servo_j is not None:
                self.on_servo_j(control, q)
            return True

        def servo_stop(*args):
            self.stop_times.append(time.time())
            return True

        control.servoJ.side_effect = servo_j
        control.servoStop.side_effect = servo_stop
        self.controls.append(control)
        return control

    def robot_config(self, bag: Path, calib: Path, records_root: Path | None = None, **overrides):
        """The follower on this rig with the RealSense camera `front` playing `bag` (frame-stepped)."""
        camera = RealSenseRGBDCameraConfig(
            playback_path=bag, calibration_path=calib, width=160, height=120, fps=FPS, read_timeout_ms=500
        )
        upper = [2 * np.pi, 2 * np.pi, ELBOW_UPPER, 2 * np.pi, 2 * np.pi, 2 * np.pi]
        kwargs = {
            "robot_ip": self.rtde.host,
            "gripper_ip": self.gripper.host,
            "gripper_port": self.gripper.port,
            "control_frequency": FPS,
            "watchdog_frequency": 5.0,
            "receive_frequency": 125.0,  # light on the shared CPUs
            "max_joint_velocity": STEP * FPS,
            "joint_upper": upper,
            # A busy CPU (CI beside a training run) must not look like a stalled controller.
            "state_timeout_s": 10.0,
            "cycle_deadline_s": 10.0,
            "cameras": {"front": camera},
            "camera_records_root": None if records_root is None else str(records_root),
        }
        return AffordTrajUR7eConfig(**{**kwargs, **overrides})


def teleop_file(path: Path, steps: int = 40) -> Path:
    """Scripted teleoperator rows: the base turns 0.02 rad per step, the elbow asks 0.1 rad beyond its limit,
    the gripper closes from step 4 on (the contact event `affordtraj-enrich` labels)."""
    rows = [[Q0[0] + 0.02 * k, Q0[1], Q0[2] + 0.1, *Q0[3:], 1.0 if k >= 4 else 0.0] for k in range(steps)]
    path.write_text(json.dumps({"names": [*JOINT_NAMES, GRIPPER_NAME], "actions": rows}))
    return path


def servo_targets(control) -> np.ndarray:
    """(n, 6) joint targets of every servoJ a control autospec received."""
    return np.array([c.args[0] for c in control.servoJ.call_args_list], dtype=np.float64).reshape(-1, 6)


def assert_only_clamped_targets(control, q_measured=Q0) -> None:
    """Every servoJ: one servo period, the configured lookahead/gain, inside the joint limits, within one step
    of the measured joints (the fake arm holds `q_measured`), TCP inside the default workspace box."""
    assert control.servoJ.called, "no servoJ was sent"
    for call in control.servoJ.call_args_list:
        q, speed, acc, period, lookahead, gain = call.args
        assert (speed, acc, lookahead, gain) == (0.0, 0.0, 0.1, 300.0), call
        assert abs(period - SERVO_PERIOD) < 1e-12, f"servoJ time {period} s, configured {SERVO_PERIOD} s"
        q = np.asarray(q)
        assert np.all(np.abs(q - np.asarray(q_measured)) <= STEP + 1e-9), f"unclamped step {q - q_measured}"
        assert q[2] <= ELBOW_UPPER + 1e-9, f"elbow target {q[2]} above its limit {ELBOW_UPPER}"
        tcp = forward_kinematics(q)[:3, 3]
        assert np.all(np.abs(tcp[:2]) <= 0.9) and 0.0 <= tcp[2] <= 1.2, tcp


def call_names(control) -> list[str]:
    """Method names of every call a control autospec received, in order."""
    return [c[0] for c in control.method_calls]


def assert_stopped_on_disconnect(control) -> None:
    """The follower's disconnect: servoStop, then the script is stopped and
    the interface closed; nothing after."""
    names = call_names(control)
    assert names[-3:] == ["servoStop", "stopScript", "disconnect"], names[-8:]


def record_config(
    rig: UR7eRig | None, bag: Path, calib: Path, root: Path, teleop: Path, robot=None, **dataset
):
    """LeRobot's `RecordConfig` for `record()`: the follower on `rig` (or the `robot` config given), the
    scripted teleoperator playing `teleop`, 2 episodes of 1 s at 10 fps into `root` (`dataset` overrides
    `DatasetRecordConfig` fields)."""
    from lerobot.configs.dataset import DatasetRecordConfig
    from lerobot.scripts.lerobot_record import RecordConfig

    from lerobot_affordtraj.teleoperators import AffordTrajScriptedConfig

    return RecordConfig(
        robot=robot or rig.robot_config(bag, calib, records_root=root),
        teleop=AffordTrajScriptedConfig(trajectory_path=str(teleop)),
        dataset=DatasetRecordConfig(**_dataset_fields("local/ur7e_rec", root, dataset)),
        display_data=False,
        play_sounds=False,
    )


def rollout_config(rig: UR7eRig, bag: Path, calib: Path, ckpt: Path, root: Path, **dataset):
    """LeRobot's `RolloutConfig` for `rollout()`: the policy at `ckpt` (as `--policy.path` loads it) on the
    follower on `rig`, episodic strategy, 2 episodes of 1 s at 10 fps recorded into `root`."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.configs.dataset import DatasetRecordConfig
    from lerobot.rollout import RolloutConfig
    from lerobot.rollout.configs import EpisodicStrategyConfig

    policy = PreTrainedConfig.from_pretrained(ckpt)
    policy.pretrained_path = ckpt
    policy.device = "cpu"
    return RolloutConfig(
        robot=rig.robot_config(bag, calib),
        policy=policy,
        strategy=EpisodicStrategyConfig(),
        dataset=DatasetRecordConfig(**_dataset_fields("local/rollout_ur7e", root, dataset)),
        fps=FPS,
        device="cpu",
        play_sounds=False,
    )


def _dataset_fields(repo_id: str, root: Path, overrides: dict) -> dict:
    fields = {
        "repo_id": repo_id,
        "root": root,
        "single_task": TASK,
        "fps": FPS,
        "episode_time_s": 1,
        "reset_time_s": 0,
        "num_episodes": 2,
        "push_to_hub": False,
        "no_stamp": True,
    }
    return {**fields, **overrides}


def assert_nothing_left_behind(timeout_s: float = 5.0) -> None:
    """No follower keepalive, fake gripper or A1 heartbeat thread, no non-daemon thread, no child process."""

    def leftovers():
        threads = [
            t
            for t in threading.enumerate()
            if t is not threading.main_thread()
            and (
                not t.daemon
                or t.name.endswith("_keepalive")
                or t.name in ("fake-robotiq", "affordtraj-a1-heartbeat")
            )
        ]
        return threads + multiprocessing.active_children()

    deadline = time.monotonic() + timeout_s
    while leftovers() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not leftovers(), f"left behind: {leftovers()}"
