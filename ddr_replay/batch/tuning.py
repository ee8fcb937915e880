"""The parameters ``ddr-replay tune`` searches, and the search itself (optuna's TPE sampler).

Why optuna's TPE: the objective is a noisy-free but non-smooth black box of a handful of
log-scaled continuous parameters (process noise, covariance scales), each evaluation costs a
replay, and the search must be seeded and reproducible; TPE (multivariate, with the constant liar
for the trials of one batch that run side by side) is the field's default for that, and optuna's
ask/tell interface lets the batch layer run the evaluations wherever it runs them. The first
trial is the starting configuration itself, so the best found is never worse than it.

Parameter specs (``--params``), each ``NAME`` or ``NAME=LOW:HIGH`` (searched in log scale):

- ``process_noise.STATE``, grouped ``process_noise.x+y`` (one value for both), or a group name:
  ``process_noise.position`` (x, y, z), ``orientation``, ``linear_velocity``, ``angular_velocity``,
  ``acceleration``; the same for ``initial_covariance``;
- ``sensor.NAME.covariance_scale``: the factor on the sensor's message covariance (on a fixed
  covariance: the factor on its diagonal);
- ``sensor.NAME.rejection_threshold`` (every part), or ``pose_`` / ``twist_`` /
  ``linear_acceleration_rejection_threshold``: the Mahalanobis gate, in sigmas.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ddr_replay.errors import UsageError, did_you_mean
from ddr_replay.scenario.ekf_config import STATE_NAMES

GROUPS = {
    "position": ("x", "y", "z"),
    "orientation": ("roll", "pitch", "yaw"),
    "linear_velocity": ("vx", "vy", "vz"),
    "angular_velocity": ("vroll", "vpitch", "vyaw"),
    "acceleration": ("ax", "ay", "az"),
}
RANGES = {
    "process_noise": (1e-5, 10.0),
    "initial_covariance": (1e-9, 10.0),
    "covariance_scale": (1e-3, 1e3),
    "rejection_threshold": (1.0, 1e3),
}
THRESHOLDS = (
    "rejection_threshold",
    "pose_rejection_threshold",
    "twist_rejection_threshold",
    "linear_acceleration_rejection_threshold",
)
PLANAR = ("x", "y", "yaw", "vx", "vy", "vyaw", "ax", "ay")  # the states two_d_mode keeps
BATCH = 4  # trials asked together (constant liar); fixed, so a seed gives the same search on any --workers
MAX_TRIALS = 100_000


@dataclass(frozen=True)
class Parameter:
    name: str  # as the user writes it: process_noise.x+y, sensor.vo.covariance_scale
    low: float
    high: float
    before: float  # its value in the starting configuration (inf: an open gate)

    @property
    def kind(self) -> str:
        return self.name.split(".")[0] if not self.name.startswith("sensor.") else self.name.split(".")[2]

    def states(self) -> tuple[str, ...]:
        return tuple(self.name.split(".", 1)[1].split("+"))

    def start(self) -> float:
        """The first trial's value: ``before`` where the range holds it, else the nearest bound."""
        return min(max(self.before, self.low), self.high) if math.isfinite(self.before) else self.high


def _native_sensor(native: dict, name: str, spec: str) -> dict:
    entries = [s for s in native["ekf"]["sensor"] if s["name"] == name]
    if not entries:
        names = ", ".join(s["name"] for s in native["ekf"]["sensor"])
        raise UsageError(f"`params` {spec!r}: no sensor named {name!r} (sensors: {names})")
    return entries[0]


def _states(text: str, spec: str) -> tuple[str, ...]:
    if text in GROUPS:
        return GROUPS[text]
    states = tuple(text.split("+"))
    for s in states:
        if s not in STATE_NAMES:
            raise UsageError(
                f"`params` {spec!r}: unknown state {s!r}"
                + did_you_mean(s, [*STATE_NAMES, *GROUPS], listing="states and groups")
            )
    if len(set(states)) != len(states):
        raise UsageError(f"`params` {spec!r}: a state named twice")
    return states


def _range(text: str, spec: str) -> tuple[float, float]:
    lo, sep, hi = text.partition(":")
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        raise UsageError(
            f"`params` {spec!r}: write NAME=LOW:HIGH with two numbers, e.g. process_noise.vx=1e-4:1"
        ) from None
    if not sep or not (math.isfinite(low) and math.isfinite(high)) or not 0 < low < high:
        raise UsageError(f"`params` {spec!r}: the range must be 0 < LOW < HIGH (the search is in log scale)")
    return low, high


def parse_param(spec: str, native: dict) -> Parameter:
    """One ``--params`` spec against the starting configuration's native mapping."""
    import numpy as np

    name, eq, rng = spec.strip().partition("=")
    parts = name.split(".")
    if parts[0] in ("process_noise", "initial_covariance") and len(parts) == 2:
        states = _states(parts[1], spec)
        name = f"{parts[0]}.{'+'.join(states)}"
        diag = np.asarray(native["ekf"][parts[0]], float).reshape(15, 15).diagonal()
        before = float(diag[STATE_NAMES.index(states[0])])
        default = RANGES[parts[0]]
    elif parts[0] == "sensor" and len(parts) == 3 and parts[2] in ("covariance_scale", *THRESHOLDS):
        entry = _native_sensor(native, parts[1], spec)
        if parts[2] == "covariance_scale":
            cov = entry.get("covariance") or {}
            before = float(cov["scale"]) if "scale" in cov else 1.0
            default = RANGES["covariance_scale"]
        else:
            keys = THRESHOLDS[1:] if parts[2] == "rejection_threshold" else (parts[2],)
            before = min(float(entry.get(k, math.inf)) for k in keys)
            default = RANGES["rejection_threshold"]
    else:
        raise UsageError(
            f"`params` {spec!r}: write process_noise.STATE[+STATE], initial_covariance.STATE, "
            "sensor.NAME.covariance_scale or sensor.NAME.rejection_threshold (optionally =LOW:HIGH)"
        )
    low, high = _range(rng, spec) if eq else default
    return Parameter(name, low, high, before)


def parse_params(specs: Sequence[str], native: dict) -> list[Parameter]:
    params = [parse_param(s, native) for s in specs]
    names = [p.name for p in params]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise UsageError(f"`params`: {dupes[0]} given twice")
    covered = [
        s
        for p in params
        if p.kind in ("process_noise", "initial_covariance")
        for s in (f"{p.kind}.{x}" for x in p.states())
    ]
    if len(covered) != len(set(covered)):
        raise UsageError("`params`: a state's process noise (or initial covariance) is in two parameters")
    return params


def default_params(native: dict, fused: set[str], sensors: Sequence[str]) -> list[Parameter]:
    """What matters for the configuration's fused state: the process noise of the states the sensors
    measure and of the pose they integrate into (in two_d_mode the planar ones; x and y as one), and
    the covariance scale of each sensor the logs have (``sensors``)."""
    two_d = bool(native["ekf"].get("two_d_mode"))
    states = set(fused)
    velocity = {
        "vx": ("x", "y"),
        "vy": ("x", "y"),
        "vz": ("z",),
        "vroll": ("roll",),
        "vpitch": ("pitch",),
        "vyaw": ("yaw",),
        "ax": ("vx",),
        "ay": ("vy",),
        "az": ("vz",),
    }
    for _ in range(2):
        for s in list(states):
            states.update(velocity.get(s, ()))
    if two_d:
        states &= set(PLANAR)
    specs = []
    if {"x", "y"} <= states:
        specs.append("process_noise.x+y")
        states -= {"x", "y"}
    specs += [f"process_noise.{s}" for s in STATE_NAMES if s in states]
    specs += [f"sensor.{name}.covariance_scale" for name in sensors]
    return parse_params(specs, native)


def changes_of(params: Sequence[Parameter], values: dict[str, float], native: dict) -> dict:
    """The ``with_ekf_changes`` names and values of one point of the search."""
    out: dict = {}
    for p in params:
        v = float(values[p.name])
        if p.kind in ("process_noise", "initial_covariance"):
            out.update({f"{p.kind}.{s}": v for s in p.states()})
            continue
        sensor = p.name.split(".")[1]
        if p.kind == "covariance_scale":
            cov = _native_sensor(native, sensor, p.name).get("covariance") or {}
            if "fixed" in cov:
                out[f"sensor.{sensor}.covariance"] = {"fixed": [d * v for d in cov["fixed"]]}
            else:
                out[f"sensor.{sensor}.covariance_scale"] = v
        else:
            keys = THRESHOLDS[1:] if p.kind == "rejection_threshold" else (p.kind,)
            out.update({f"sensor.{sensor}.{k}": v for k in keys})
    return out


def search(
    evaluate: Callable[[list[dict]], list[float]],
    params: Sequence[Parameter],
    *,
    trials: int,
    seed: int,
    done: Callable[[dict], None] | None = None,
    batch: int = BATCH,
) -> list[dict]:
    """``trials`` points chosen by a seeded TPE sampler, ``batch`` at a time: ``evaluate`` takes the
    points ({name: value}) of a batch and returns their objective values (inf: failed). Returns one
    record per trial, in order: number, values, objective."""
    optuna = _optuna()
    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial({p.name: p.start() for p in params})
    records: list[dict] = []
    while len(records) < trials:
        asked = [study.ask() for _ in range(min(batch, trials - len(records)))]
        points = [{p.name: t.suggest_float(p.name, p.low, p.high, log=True) for p in params} for t in asked]
        values = evaluate(points)
        for trial, point, value in zip(asked, points, values, strict=True):
            finite = value is not None and math.isfinite(value)
            study.tell(trial, value if finite else None, state=None if finite else optuna.trial.TrialState.FAIL)
            record = {"number": trial.number, "values": point, "objective": value if finite else math.inf}
            records.append(record)
            if done:
                done(record)
    return records


def best(records: Sequence[dict]) -> dict:
    """The first trial of the lowest objective."""
    return min(records, key=lambda r: (r["objective"], r["number"]))


def _optuna():
    try:
        import optuna
    except ImportError:
        raise UsageError("ddr-replay tune needs optuna: pip install 'optuna>=4'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna
