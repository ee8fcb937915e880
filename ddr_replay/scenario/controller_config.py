"""The trajectory-tracking controller's parameters (docs/method.md sections 2-7) and its presets.

Every **(option)** of the method is a field here: ``d`` (centre-of-mass offset), ``rbf_input``,
``vr_dot``, ``conversion``. Presets hold the paper's values; any field can be overridden.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ddr_replay.checks import choice, number, numbers, text
from ddr_replay.errors import ConfigError, did_you_mean

PAPER_CENTRES = (-1.0, -0.5, -0.25, 0.25, 0.5, 1.0)
PAPER_WIDTHS = (0.3, 0.2, 0.1, 0.1, 0.2, 0.3)


@dataclass(frozen=True)
class ReferenceConfig:
    """The reference the robot tracks. ``kind``: circle, line, figure8, path."""

    kind: str = "circle"
    cx: float = 0.0
    cy: float = 0.0
    r: float = 0.5
    omega: float = 0.5  # rad/s, signed: > 0 counter-clockwise
    phase: float = 0.0  # rad: the angle on the circle at t = 0
    t0_ns: int | None = None  # when t = 0; None: the controller start (first /cmd_vel)
    x0: float = 0.0  # line: start point, heading and speed
    y0: float = 0.0
    heading: float = 0.0
    speed: float = 0.2
    a: float = 1.0  # figure8: half-width
    path: str = ""  # path: a CSV/TUM file or "topic:/name"

    def to_json(self) -> dict:
        """The fields this kind of reference uses."""
        used = {
            "circle": ("cx", "cy", "r", "omega", "phase"),
            "line": ("x0", "y0", "heading", "speed"),
            "figure8": ("cx", "cy", "a", "omega"),
            "path": ("path",),
        }[self.kind]
        return {"kind": self.kind, **{k: getattr(self, k) for k in used}, "t0_ns": self.t0_ns}


@dataclass(frozen=True)
class ControllerConfig:
    preset: str = "create3"
    # plant model (docs/method.md section 2)
    m: float = 2.5
    I_z: float = 0.5
    d: float = 0.0  # centre of mass ahead of the axle midpoint (option; 0 makes C = 0)
    R: float = 0.035  # wheel radius
    L: float = 0.287  # the paper's "wheel separation", used as printed (section 2)
    # inner loop (section 3)
    lambda_v: float = 1.0
    lambda_omega: float = 1.0
    eta_v: float = 0.8
    eta_omega: float = 0.8
    centres_v: tuple[float, ...] = PAPER_CENTRES
    widths_v: tuple[float, ...] = PAPER_WIDTHS
    centres_omega: tuple[float, ...] = PAPER_CENTRES
    widths_omega: tuple[float, ...] = PAPER_WIDTHS
    w0_v: tuple[float, ...] = (0.0,) * 6
    w0_omega: tuple[float, ...] = (0.0,) * 6
    rbf_input: str = "v"  # option: "v" (the measured velocity, as the paper writes) or "v_tilde"
    vr_dot: str = (
        "backward"  # option: "backward" difference of v_r, or "feedforward" (the reference's analytic derivative)
    )
    # outer loop (section 4)
    k1: float = 0.5
    k2: float = 1.0
    k3: float = 1.5
    # torque -> command (section 5)
    conversion: str = "measured"  # option: "measured" (cmd = v + dt v') or "integrate" (cmd += dt v')
    max_speed: float = 0.46
    max_yaw_rate: float = 1.9
    wheel_base: float = 0.233  # for the per-wheel speed limit (the robot's own separation)
    rate_hz: float = 20.0
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)

    @property
    def eta_zero(self) -> bool:
        return self.eta_v == 0.0 and self.eta_omega == 0.0

    def to_json(self) -> dict:
        out = dataclasses.asdict(self)
        out["reference"] = self.reference.to_json()
        return out


PRESETS = {
    "create3": ControllerConfig(),
    "bumperbot": ControllerConfig(
        preset="bumperbot",
        m=0.10054,
        I_z=0.003,
        R=0.034,
        L=0.17,
        lambda_v=3.0,
        lambda_omega=3.0,
        eta_v=10.0,
        eta_omega=10.0,
        max_speed=1.0,
        max_yaw_rate=3.0,
        wheel_base=0.17,
        reference=ReferenceConfig(r=1.0, omega=0.4),
    ),
}
CHOICES = {
    "rbf_input": ("v", "v_tilde"),
    "vr_dot": ("backward", "feedforward"),
    "conversion": ("measured", "integrate"),
}
REFERENCE_KINDS = ("circle", "line", "figure8", "path")


def controller_preset(name: str) -> ControllerConfig:
    if name not in PRESETS:
        raise ConfigError(f"`preset` {name!r}: unknown controller preset (presets: {', '.join(PRESETS)})")
    return PRESETS[name]


def with_overrides(cfg: ControllerConfig, values: dict, *, where: str = "controller") -> ControllerConfig:
    """``cfg`` with fields replaced; ``eta`` / ``lambda`` set both components; ``reference.*`` keys or a
    ``reference`` table change the reference. Unknown keys are errors naming the closest valid one."""
    names = {f.name for f in dataclasses.fields(cfg)}
    ref_names = {f.name for f in dataclasses.fields(ReferenceConfig)}
    changes: dict = {}
    ref_changes: dict = {}
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: a table of parameter = value, not {values!r}")
    for key, value in values.items():
        key = str(key)
        if key == "eta":
            # checked as the name given (the check of both components below would name eta_v)
            changes["eta_v"] = changes["eta_omega"] = number(value, f"{where}: eta", low=0)
        elif key == "lambda":
            changes["lambda_v"] = changes["lambda_omega"] = number(value, f"{where}: lambda", low=0)
        elif key == "reference" and isinstance(value, dict):
            for k, v in value.items():
                ref_changes[str(k)] = v
        elif key == "reference":
            raise ConfigError(
                f"{where}: reference {value!r}: must be a table of reference parameters (kind, cx, cy, r, omega, ...)"
            )
        elif key.startswith("reference."):
            ref_changes[key.split(".", 1)[1]] = value
        elif key in names and key != "reference":
            changes[key] = value
        else:
            valid = sorted(names | {"eta", "lambda"} | {f"reference.{n}" for n in ref_names})
            hint = did_you_mean(key, valid, listing="parameters")
            raise ConfigError(f"{where}: unknown parameter {key!r}{hint}")
    for key in ref_changes:
        if key not in ref_names:
            raise ConfigError(f"{where}: unknown reference parameter {key!r}{did_you_mean(key, ref_names)}")
    for key, allowed in CHOICES.items():
        if key in changes:
            choice(changes[key], f"{where}: {key}", allowed)
    for key, value in list(changes.items()):
        current = getattr(cfg, key)
        if isinstance(current, tuple):
            changes[key] = numbers(value, f"{where}: {key}")
        elif isinstance(current, float):
            changes[key] = number(value, f"{where}: {key}")
        elif key == "preset":
            changes[key] = choice(value, f"{where}: preset", tuple(PRESETS))
    ref = cfg.reference
    if ref_changes:
        typed: dict[str, Any] = {}  # ReferenceConfig's fields, checked above
        for k, v in ref_changes.items():
            name = f"{where}: reference.{k}"
            if k == "kind":
                typed[k] = choice(v, name, REFERENCE_KINDS)
            elif k == "path":
                typed[k] = text(v, name)
            elif k == "t0_ns":
                typed[k] = None if v is None else number(v, name, low=0, high=2**63 - 1, integer=True)
            else:
                typed[k] = number(v, name)
        ref = dataclasses.replace(ref, **typed)
    out = dataclasses.replace(cfg, **changes, reference=ref)
    check_controller(out, where)
    return out


# (low, low_open): the range of each number of a controller configuration; every one is finite.
POSITIVE = ("m", "I_z", "R", "L", "max_speed", "max_yaw_rate", "wheel_base")
NON_NEGATIVE = ("lambda_v", "lambda_omega", "eta_v", "eta_omega", "k1", "k2", "k3")
MAX_RATE_HZ = 1000.0


def check_controller(cfg: ControllerConfig, where: str = "controller") -> None:
    """A ConfigError naming ``where`` and the parameter unless every value has a meaning: masses,
    lengths and limits positive, gains and rates not negative, RBF widths positive and the RBF lists
    of one length, the reference a real circle / line / figure eight."""
    for name in POSITIVE:
        number(getattr(cfg, name), f"{where}: {name}", low=0, low_open=True)
    for name in NON_NEGATIVE:
        number(getattr(cfg, name), f"{where}: {name}", low=0)
    number(cfg.d, f"{where}: d")
    number(cfg.rate_hz, f"{where}: rate_hz", low=0, low_open=True, high=MAX_RATE_HZ)
    for axis in ("v", "omega"):
        centres, widths, w0 = (getattr(cfg, f"{n}_{axis}") for n in ("centres", "widths", "w0"))
        if not centres or len(centres) != len(widths) or len(centres) != len(w0):
            raise ConfigError(
                f"{where}: centres_{axis}, widths_{axis} and w0_{axis} must be lists of one length "
                f"(not {len(centres)}, {len(widths)}, {len(w0)})"
            )
        numbers(list(centres), f"{where}: centres_{axis}")
        numbers(list(widths), f"{where}: widths_{axis}", low=0, low_open=True)
        numbers(list(w0), f"{where}: w0_{axis}")
    check_reference(cfg.reference, f"{where}: reference")


def check_reference(ref: ReferenceConfig, where: str = "reference") -> None:
    for name in ("cx", "cy", "phase", "x0", "y0", "heading"):
        number(getattr(ref, name), f"{where}.{name}")
    if ref.kind == "circle":
        number(ref.r, f"{where}.r", low=0, low_open=True)
    if ref.kind == "figure8":
        number(ref.a, f"{where}.a", low=0, low_open=True)
    if ref.kind in ("circle", "figure8"):
        number(ref.omega, f"{where}.omega")
        if ref.omega == 0:
            raise ConfigError(f"{where}.omega 0.0: must be a finite number other than 0 (rad/s)")
    else:
        number(ref.omega, f"{where}.omega")
    number(ref.speed, f"{where}.speed", low=0, low_open=ref.kind == "line")
    if ref.kind == "path" and not ref.path:
        raise ConfigError(f"{where}.path: a path reference needs a file or topic:/name")
