"""simulate: the closed-loop simulator's log."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ddr_replay.errors import UsageError


def simulate(
    out: str | Path,
    *,
    preset: str = "create3",
    controller: str = "intelligent",
    eta: float | None = None,
    floor: str = "smooth",
    duration_s: float = 90.0,
    seed: int = 0,
    storage: str = "mcap",
    vo_failures: Sequence[str] = (),
    overrides: dict | None = None,
    trajectory: str = "circle",
    delays: Sequence[str] = (),
    room: str | None = None,
    force: bool = False,
    progress=None,
) -> dict:
    """Run the closed-loop simulator and write an ordinary ROS 2 log (atomically: a temporary sibling
    renamed into place). ``room`` (a built-in room's name or a room file) turns on the realistic
    sensor suite: /scan ray-cast in it, /odom_rf2o from those scans, drifting wheel and visual odometry."""
    import shutil
    import tempfile

    from ddr_replay.logs.writer import STORAGES
    from ddr_replay.outputs import output_file, replace_with
    from ddr_replay.simulation import SimulationConfig
    from ddr_replay.simulation import simulate as run_simulation
    from ddr_replay.simulation.sensors import VoFailure
    from ddr_replay.simulation.simulator import MAX_DURATION_S

    if storage not in STORAGES or storage == "rosbag1":
        raise UsageError(f"`storage` {storage!r}: choose sqlite3, mcap or mcap-file")
    failures = []
    for text in vo_failures:
        a, sep, b = text.partition("-")
        try:
            failures.append(VoFailure(float(a), float(b)))
        except ValueError:
            raise UsageError(f"`vo_failures` {text!r}: write START-END in seconds since the log's start") from None
        start, end = failures[-1].start_s, failures[-1].end_s
        if not sep or not (0 <= start < end <= MAX_DURATION_S):  # NaN fails every comparison
            raise UsageError(
                f"`vo_failures` {text!r}: write START-END in seconds since the log's start, "
                f"0 <= START < END <= {MAX_DURATION_S:g}"
            )
    cfg = SimulationConfig(
        preset=preset,
        controller=controller,
        eta=eta,
        floor=floor,
        duration_s=duration_s,
        seed=seed,
        vo_failures=tuple(failures),
        controller_overrides=overrides or {},
        trajectory=trajectory,
        delays=_delays(delays),
        room=room,
    )
    cfg.check()
    out = Path(out)
    with output_file(out, force=force, command="simulate", log_folder=True):
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
        try:
            staged = tmp / out.name
            summary = run_simulation(cfg, staged, storage=storage, progress=progress)
            replace_with(staged, out, tmp)  # a folder that held a log (check_log_target), or a file
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    summary["path"] = str(out)
    return summary


def _delays(items: Sequence[str]) -> tuple[tuple[str, float], ...]:
    """``--delay /imu=0.03``: that sensor's header stamps are 0.03 s late (and it publishes that late)."""
    from ddr_replay.logs.offsets import parse_offsets

    return parse_offsets(items, "`delays`")
