"""Regenerate the bundled sample logs, bit for bit: ``python sample_logs/generate.py [--out DIR]``.

Every log is a closed-loop run of ``ddr-replay simulate`` (the paper's circle, the paper's EKF in
the loop); the table in README.md describes them. Deterministic: same code, same bytes.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
from pathlib import Path

from ddr_replay.simulation import SimulationConfig, simulate
from ddr_replay.simulation.sensors import LIDAR, VoFailure

DURATION_S = 75.0
SQLITE_DURATION_S = 50.0  # sqlite3 stores each message compressed on its own (2.4x MCAP's chunks)
DELAYS = (("/imu", 0.03), ("/odom_rf2o", 0.05))
# What a robot records (the realistic sensor suite): a room, /scan ray-cast in it, /odom_rf2o registered
# scan to scan from those scans, wheel and visual odometry that drift. Ranges in 1/256 m (4 mm, below
# the 1 cm noise) and no intensities keep the nine logs under 20 MB.
ROOM = "lab"
SAMPLE_LIDAR = dataclasses.replace(LIDAR, quantum=1.0 / 256.0, intensities=False)
_LOGS = {
    # name: (config, storage)
    "create3_fbl_smooth": (
        SimulationConfig(controller="fbl", floor="smooth", duration_s=SQLITE_DURATION_S, seed=11),
        "sqlite3",
    ),
    "create3_intelligent_smooth": (
        SimulationConfig(controller="intelligent", floor="smooth", duration_s=SQLITE_DURATION_S, seed=11),
        "sqlite3",
    ),
    "create3_fbl_rugged": (SimulationConfig(controller="fbl", floor="rugged", duration_s=DURATION_S, seed=12), "mcap"),
    "create3_intelligent_rugged": (
        SimulationConfig(controller="intelligent", floor="rugged", duration_s=DURATION_S, seed=12),
        "mcap",
    ),
    "create3_fbl_soft.mcap": (
        SimulationConfig(controller="fbl", floor="soft", duration_s=DURATION_S, seed=13),
        "mcap-file",
    ),
    "create3_intelligent_soft.mcap": (
        SimulationConfig(controller="intelligent", floor="soft", duration_s=DURATION_S, seed=13),
        "mcap-file",
    ),
    "bumperbot_intelligent_rugged": (
        SimulationConfig(preset="bumperbot", controller="intelligent", floor="rugged", duration_s=DURATION_S, seed=14),
        "mcap",
    ),
    "create3_intelligent_vo_failure": (
        SimulationConfig(
            controller="intelligent",
            floor="smooth",
            duration_s=DURATION_S,
            seed=15,
            vo_failures=(VoFailure(30.0, 40.0),),
        ),
        "mcap",
    ),
    # sync's sample: a figure eight (the yaw rate swings both ways), the IMU stamped 30 ms late, the
    # lidar odometry 50 ms late (`ddr-replay sync` recovers them; `run --sync` undoes them)
    "create3_figure8_delayed": (
        SimulationConfig(
            controller="intelligent", floor="rugged", duration_s=90.0, seed=16, trajectory="figure8", delays=DELAYS
        ),
        "mcap",
    ),
}
LOGS = {
    name: (dataclasses.replace(cfg, room=ROOM, lidar=SAMPLE_LIDAR), storage) for name, (cfg, storage) in _LOGS.items()
}


def numerics() -> str:
    """What the last bits of the simulation depend on besides the code: numpy (and the OpenBLAS it
    bundles) and the CPU features its kernels dispatch on. Same code and same numerics, same bytes."""
    import hashlib
    import platform

    import numpy as np
    from numpy._core._multiarray_umath import __cpu_features__

    features = ",".join(sorted(k for k, on in __cpu_features__.items() if on))
    return f"numpy {np.__version__} {platform.machine()} {hashlib.sha256(features.encode()).hexdigest()[:12]}"


# The numerics the committed logs were generated with (python sample_logs/generate.py --numerics).
GENERATED_WITH = "numpy 2.4.6 x86_64 e905ca5f201d"


def generate(out: Path, names=None) -> list[Path]:
    written = []
    for name, (cfg, storage) in LOGS.items():
        if names and name not in names:
            continue
        target = out / name
        if target.exists():
            shutil.rmtree(target) if target.is_dir() else target.unlink()
        simulate(cfg, target, storage=storage)
        written.append(target)
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent)
    ap.add_argument("names", nargs="*", help="only these logs")
    ap.add_argument("--numerics", action="store_true", help="print this machine's numerics and stop")
    args = ap.parse_args()
    if args.numerics:
        print(numerics())
        return
    if numerics() != GENERATED_WITH:
        print(
            f"note: these numerics ({numerics()}) are not the committed logs' ({GENERATED_WITH}); "
            "update GENERATED_WITH if you commit what this writes"
        )
    for path in generate(args.out, args.names):
        size = sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else path.stat().st_size
        print(f"wrote {path} ({size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
