"""The closed loop: plant at 1 kHz, sensors at their rates, the EKF and the controller at 20 Hz.

At each control tick ``t_k`` (from the controller start, every ``1 / rate_hz``): the sensors sampled
at or before ``t_k`` are fused (the EKF in the loop sees a measurement at its stamp), the
controller steps on the fused state with ``dt = t_k - t_(k-1)``, and its command is logged on
``/cmd_vel`` at ``t_k`` and reaches the robot after the actuator delay. These are the tick rules of
``ddr_replay.control.resim``, so ``ddr-replay control`` reproduces the logged commands. The robot
starts at rest at the origin of ``odom`` facing +x, on the reference circle.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ddr_replay import __version__
from ddr_replay.control import IntelligentController, make_reference
from ddr_replay.errors import ConfigError, UsageError
from ddr_replay.estimation.prepare import Frames
from ddr_replay.estimation.streaming import StreamingEkf
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.writer import LogWriter
from ddr_replay.scenario.controller_config import ControllerConfig, ReferenceConfig, controller_preset, with_overrides
from ddr_replay.scenario.presets import load_preset
from ddr_replay.simulation.floors import FLOORS
from ddr_replay.simulation.lidar import LidarModel
from ddr_replay.simulation.plant import Plant
from ddr_replay.simulation.robots import ROBOTS
from ddr_replay.simulation.rooms import ROOMS, RoomSpec, check_fits, load_room, room_of_mapping
from ddr_replay.simulation.sensors import (
    ERRORS,
    LIDAR,
    LIDAR_HEIGHT,
    ErrorModel,
    Sensors,
    VoFailure,
    message_of,
    records_of,
    rf2o_like,
    static_transforms,
)
from ddr_replay.transforms import TransformBuffer

if TYPE_CHECKING:
    from ddr_replay.scan_odometry import ScanOdometryConfig

START_NS = 1_767_225_600_000_000_000  # 2026-01-01 00:00:00 UTC: every simulated log starts here
PHYSICS_DT_MS = 1.0
MAX_DURATION_S = 3600.0  # an hour of closed loop: 3.6 M physics steps and its sensor records in memory
CONTROLLERS = ("fbl", "intelligent")
TRAJECTORIES = ("circle", "figure8")  # figure8: yaw rate swinging both ways (what `sync` needs to see delays)
MAX_DELAY_S = 1.0
EKF_TOPICS = {"wheel_odom": "/odom", "imu": "/imu", "lidar_odom": "/odom_rf2o", "visual_odom": "/visual_odom"}


@dataclass(frozen=True)
class SimulationConfig:
    preset: str = "create3"  # robot and controller preset: create3 or bumperbot
    controller: str = "intelligent"  # fbl (eta = 0) or intelligent
    eta: float | None = None  # learning rate of the intelligent controller; None: the preset's
    floor: str = "smooth"
    duration_s: float = 90.0  # controller running time
    seed: int = 0
    lead_in_s: float = 1.0  # sensors and EKF run this long before the controller starts
    vo_failures: tuple[VoFailure, ...] = ()
    controller_overrides: dict = field(default_factory=dict)
    trajectory: str = "circle"
    delays: tuple[tuple[str, float], ...] = ()  # (topic, s): its header stamps are that late (the loop is not)
    # The realistic sensor suite (simulate --room): what the lidar sees (a built-in room's name, a
    # room file or a RoomSpec), /scan ray-cast in it, /odom_rf2o the scan odometry of those scans,
    # drifting wheel and visual odometry. None: the abstract pose sensors (the sample logs').
    room: str | RoomSpec | None = None
    lidar: LidarModel | None = None  # the suite's lidar (None: sensors.LIDAR); a log's scenario sets it
    errors: ErrorModel | None = None  # the suite's error model (None: sensors.ERRORS); likewise
    # the suite's /odom_rf2o registration (None: sensors.rf2o_like, scan-to-scan); likewise
    scan_odometry: ScanOdometryConfig | None = None

    def check(self) -> None:
        if not isinstance(self.preset, str) or self.preset not in ROBOTS:
            raise UsageError(f"`preset` {self.preset!r}: choose one of {', '.join(ROBOTS)}")
        if not isinstance(self.controller, str) or self.controller not in CONTROLLERS:
            raise UsageError(f"`controller` {self.controller!r}: choose fbl or intelligent")
        if not isinstance(self.floor, str) or self.floor not in FLOORS:
            raise UsageError(f"`floor` {self.floor!r}: choose one of {', '.join(FLOORS)}")
        from ddr_replay.checks import option

        option(self.duration_s, "`duration_s`", low=0, low_open=True, high=MAX_DURATION_S)
        option(self.seed, "`seed`", low=0, high=2**63 - 1, integer=True)
        if self.eta is not None:
            option(self.eta, "`eta`", low=0)
        if self.controller == "fbl" and self.eta not in (None, 0.0):
            raise UsageError("`eta` applies to the intelligent controller; fbl is eta = 0")
        if self.trajectory not in TRAJECTORIES:
            raise UsageError(f"`trajectory` {self.trajectory!r}: choose one of {', '.join(TRAJECTORIES)}")
        rates = Sensors.RATES if self.room is None else Sensors.REALISTIC_RATES
        delayable = [t for t in rates if t != "/ground_truth"]
        for topic, seconds in self.delays:
            if topic not in delayable:
                raise UsageError(f"`delays` {topic}: the simulator's sensor topics are {', '.join(delayable)}")
            option(seconds, f"`delays` {topic}", low=-MAX_DELAY_S, high=MAX_DELAY_S)
        for f in self.vo_failures:  # the log's scenario records them: one that never happened must not be
            if not f.start_s < self.duration_s:
                raise UsageError(
                    f"`vo_failures` {f.start_s:g}-{f.end_s:g}: starts at or after the end of the run "
                    f"({self.duration_s:g} s)"
                )
        if self.room is not None and not isinstance(self.room, str | RoomSpec):
            raise UsageError(f"`room` {self.room!r}: one of {', '.join(ROOMS)} or a room file")


def room_for(cfg: SimulationConfig, ctrl: ControllerConfig) -> RoomSpec | None:
    """The configuration's room (None: none), checked to hold the reference path (one period of it,
    from the start)."""
    if cfg.room is None:
        return None
    spec = load_room(cfg.room)
    omega = abs(ctrl.reference.omega or 0.0)
    t = np.linspace(0.0, 2 * math.pi / omega if omega else 60.0, 721)
    sample = make_reference(ctrl.reference).at(t)
    path = np.vstack([[0.0, 0.0], np.column_stack([sample.x, sample.y])])
    check_fits(spec, path, (cfg.lidar or LIDAR).range_max)
    return spec


def _sensor_models(scenario: dict) -> dict:
    """The realistic suite's lidar and error model as a log's scenario recorded them."""
    models = scenario.get("sensor_models")
    if not isinstance(models, dict):
        return {}
    out: dict = {}
    try:
        if isinstance(models.get("lidar"), dict):
            lidar = dict(models["lidar"])
            lidar["mount"] = tuple(float(v) for v in lidar.get("mount", LIDAR.mount))
            out["lidar"] = LidarModel(**lidar)
        if isinstance(models.get("errors"), dict):
            out["errors"] = ErrorModel(**models["errors"])
        if isinstance(models.get("scan_odometry"), dict):
            from ddr_replay.scan_odometry import ScanOdometryConfig

            out["scan_odometry"] = ScanOdometryConfig.from_mapping(models["scan_odometry"], "the log's scan_odometry")
    except (TypeError, ValueError) as err:
        raise ConfigError(f"the log's sensor_models: {err}") from None
    return out


def config_of_scenario(scenario: dict, **changes) -> SimulationConfig:
    """The configuration a simulated log's scenario was written with (its controller parameters that
    differ from the preset's as overrides), with ``changes``: the closed loop run again, what-if."""
    keys = ("preset", "controller", "eta", "floor", "duration_s", "seed")
    values = {k: scenario[k] for k in keys if k in scenario}
    if scenario.get("trajectory"):
        values["trajectory"] = scenario["trajectory"]
    if isinstance(scenario.get("delays"), dict):
        values["delays"] = tuple((str(k), float(v)) for k, v in scenario["delays"].items())
    if "preset" not in values or "floor" not in values:
        raise ConfigError("the log's scenario was not written by the simulator (no preset and floor)")
    if values.get("controller") == "fbl":
        values["eta"] = None
    values.update(changes)
    if changes.get("controller") == "fbl" and "eta" not in changes:
        values["eta"] = None  # FBL is eta = 0: a swept controller does not inherit the log's rate
    import json

    base = json.loads(json.dumps(controller_preset(str(values["preset"])).to_json()))  # lists, as the log has them
    params = scenario.get("controller_params") or {}
    overrides = {
        k: v
        for k, v in params.items()
        if k not in ("preset", "eta_v", "eta_omega", "reference") and k in base and base[k] != v
    }
    if isinstance(scenario.get("room"), dict):
        room = scenario["room"]
        values["room"] = room_of_mapping(room, str(room.get("name", "room")), where="the log's room")
        values.update(_sensor_models(scenario))
    failures = tuple(
        VoFailure(**{**f, "jump": tuple(f.get("jump", VoFailure.jump))}) for f in scenario.get("vo_failures", [])
    )
    duration = values.get("duration_s")
    if isinstance(duration, int | float) and not isinstance(duration, bool):
        # a shorter run again (a swept duration) ends before the log's later failures: they do not happen
        failures = tuple(f for f in failures if f.start_s < duration)
    try:
        return SimulationConfig(**values, vo_failures=failures, controller_overrides=overrides)
    except TypeError as err:
        raise ConfigError(f"simulate: {err}") from None


def controller_for(cfg: SimulationConfig) -> ControllerConfig:
    base = controller_preset(cfg.preset)
    eta = 0.0 if cfg.controller == "fbl" else (base.eta_v if cfg.eta is None else cfg.eta)
    r, w = base.reference.r, base.reference.omega
    t0_ns = START_NS + round(cfg.lead_in_s * 1e9)
    if cfg.trajectory == "figure8":
        # A figure eight centred on the start point, at the circle's rate: half-width 0.8 r, so about
        # as fast as the circle; its yaw rate swings both ways every lap (what `sync` needs).
        ref = ReferenceConfig(kind="figure8", cx=0.0, cy=0.0, a=0.8 * r, omega=w, t0_ns=t0_ns)
    else:
        # The circle through the start pose (origin, facing +x), counter-clockwise: centre (0, r).
        ref = ReferenceConfig(kind="circle", cx=0.0, cy=r, r=r, omega=w, phase=-math.pi / 2, t0_ns=t0_ns)
    ctrl = dataclasses.replace(base, eta_v=eta, eta_omega=eta, reference=ref)
    return (
        with_overrides(ctrl, cfg.controller_overrides, where="`controller_overrides`")
        if cfg.controller_overrides
        else ctrl
    )


def scenario_of(cfg: SimulationConfig, ctrl: ControllerConfig, room: RoomSpec | None = None) -> dict:
    params = ctrl.to_json()
    reference = params.pop("reference")
    return {
        "generator": f"ddr-replay {__version__} simulate",
        "preset": cfg.preset,
        "controller": cfg.controller,
        "eta": ctrl.eta_v,
        "floor": cfg.floor,
        "seed": cfg.seed,
        "duration_s": cfg.duration_s,
        "controller_start_ns": reference["t0_ns"],
        "reference": reference,
        "controller_params": params,
        "ekf": "preset paper",
        "robot": ROBOTS[cfg.preset].to_json(),
        "floor_params": FLOORS[cfg.floor].to_json(),
        "vo_failures": [dataclasses.asdict(f) for f in cfg.vo_failures],
        "topics": {"cmd_vel": "/cmd_vel", "ground_truth": "/ground_truth", **EKF_TOPICS},
        # only where set: the scenarios of the circle logs without delays stay as they were
        **({"trajectory": cfg.trajectory} if cfg.trajectory != "circle" else {}),
        **({"delays": dict(cfg.delays)} if cfg.delays else {}),
        # the realistic sensor suite only: the room and the sensor models (what re-simulation needs)
        **(_realistic_scenario(cfg, room) if room is not None else {}),
    }


def _realistic_scenario(cfg: SimulationConfig, room: RoomSpec) -> dict:
    lidar = cfg.lidar or LIDAR
    return {
        "sensor_suite": "realistic",
        "room": room.to_json(),
        "sensor_models": {
            "lidar": {k: v for k, v in dataclasses.asdict(lidar).items() if k != "extra"},
            "lidar_height": LIDAR_HEIGHT,
            "errors": dataclasses.asdict(cfg.errors or ERRORS),
            "scan_odometry": dataclasses.asdict(cfg.scan_odometry or rf2o_like(lidar)),
        },
    }


def _ekf_inputs(ekf_cfg):
    """The paper preset's sensors on this simulator's topics (kinds resolved as the replay does)."""
    inputs = []
    for i, sensor in enumerate(ekf_cfg.sensors):
        role = sensor.topic.removeprefix("role:")
        topic = EKF_TOPICS[role]
        inputs.append((i, dataclasses.replace(sensor, kind="imu" if role == "imu" else "odom"), topic))
    return inputs


def simulate(
    cfg: SimulationConfig, out: str | Path, *, storage: str = "mcap", progress: Callable[[float], None] | None = None
) -> dict:
    """Run the closed loop and write the log to ``out``; returns a summary."""
    cfg.check()
    robot, floor = ROBOTS[cfg.preset], FLOORS[cfg.floor]
    ctrl_cfg = controller_for(cfg)
    room = room_for(cfg, ctrl_cfg)
    scenario = scenario_of(cfg, ctrl_cfg, room)
    if room is not None:
        scenario["topics"] = {**scenario["topics"], "scan": "/scan"}
    t0_ns = ctrl_cfg.reference.t0_ns
    assert t0_ns is not None  # controller_for sets it
    plant = Plant(robot, floor)
    lidar = cfg.lidar or LIDAR
    sensors = Sensors(
        robot,
        cfg.seed,
        START_NS,
        cfg.vo_failures,
        cfg.delays,
        room=None if room is None else room.room(),
        errors=cfg.errors,
        lidar=lidar,
        scan_odometry=cfg.scan_odometry,
    )
    tfs = static_transforms(lidar if room is not None else None)
    ekf_cfg = load_preset("paper")
    frames = Frames(
        TransformBuffer.from_static([(p, c, np.asarray(t), np.asarray(q)) for p, c, t, q in tfs]),
        ekf_cfg.base_link_frame,
    )
    ekf = StreamingEkf(ekf_cfg, _ekf_inputs(ekf_cfg), frames)
    controller = IntelligentController(ctrl_cfg, make_reference(ctrl_cfg.reference))
    ekf_topics = set(EKF_TOPICS.values())
    period_ms = 1000.0 / ctrl_cfg.rate_hz
    lead_ms = cfg.lead_in_s * 1000.0
    end_ms = lead_ms + cfg.duration_s * 1000.0
    out = Path(out)
    messages: list[tuple[int, str, object, str]] = []
    pending: dict[str, list] = {t: [] for t in ekf_topics}
    with LogWriter(out, storage=storage, scenario=scenario, compression="zstd") as writer:
        f = MessageFactory(writer.ts)
        messages.append(
            (
                START_NS,
                "/tf_static",
                f.tf_message([f.transform_stamped(START_NS, p, c, t, q) for p, c, t, q in tfs]),
                "tf2_msgs/msg/TFMessage",
            )
        )
        next_tick = lead_ms
        prev_tick_ns: int | None = None
        step = 0
        n_steps = round(end_ms / PHYSICS_DT_MS)
        while step <= n_steps:
            t_ms = step * PHYSICS_DT_MS
            for sample in sensors.due(t_ms, plant.s):
                if sample.topic in ekf_topics:
                    pending[sample.topic].append(sample)
                messages.append((sample.log_ns, sample.topic, message_of(sample, f), sample.msgtype))
                if sample.topic == "/odom":
                    v = sample.values
                    messages.append(
                        (
                            sample.log_ns + 100_000,
                            "/tf",
                            f.tf_message(
                                [
                                    f.transform_stamped(
                                        sample.stamp_ns + sample.late_ns,
                                        "odom",
                                        "base_link",
                                        v["position"],
                                        v["orientation"],
                                    )
                                ]
                            ),
                            "tf2_msgs/msg/TFMessage",
                        )
                    )
            if t_ms + 1e-9 >= next_tick and t_ms <= end_ms + 1e-9:
                tick_ns = START_NS + round(t_ms * 1e6)
                for topic, items in pending.items():
                    if items:
                        ekf.add(topic, records_of(items))
                        items.clear()
                x = ekf.advance()
                dt = 1.0 / ctrl_cfg.rate_hz if prev_tick_ns is None else (tick_ns - prev_tick_ns) / 1e9
                prev_tick_ns = tick_ns
                st = controller.step(
                    (tick_ns - t0_ns) / 1e9, float(x[0]), float(x[1]), float(x[5]), float(x[6]), float(x[11]), dt
                )
                v_cmd, w_cmd = float(st.cmd[0]), float(st.cmd[1])
                messages.append(
                    (tick_ns, "/cmd_vel", f.twist((v_cmd, 0.0, 0.0), (0.0, 0.0, w_cmd)), "geometry_msgs/msg/Twist")
                )
                plant.command(t_ms / 1000.0, v_cmd, w_cmd)
                next_tick += period_ms
            plant.step(PHYSICS_DT_MS / 1000.0)
            sensors.integrate(plant.s, PHYSICS_DT_MS / 1000.0)
            step += 1
            if progress is not None and step % 1000 == 0:
                progress(min(1.0, t_ms / end_ms))
        messages.sort(key=lambda m: m[0])
        for log_ns, topic, msg, msgtype in messages:
            writer.write(topic, log_ns, msg, msgtype)
    if progress is not None:
        progress(1.0)
    return {
        "path": str(out),
        "storage": storage,
        "messages": len(messages),
        "scenario": scenario,
        "final_true_pose": [plant.s.x, plant.s.y, plant.s.theta],
    }
