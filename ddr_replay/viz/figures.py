"""Static figures for papers (matplotlib, no display needed): the trajectory against the reference,
and the velocity errors over time; FBL and the intelligent controller side by side when both given."""

from __future__ import annotations

from pathlib import Path

from ddr_replay.outputs import atomic_path
from ddr_replay.viz.scene import Scene

FORMATS = ("png", "pdf")


def _figure(**kwargs):
    """A figure of matplotlib's object API: no pyplot, so no global backend switched under a user's
    notebook, and safe to draw in a worker thread."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def preload() -> None:
    """Imports what drawing and saving a figure needs (a side process does it ahead of its job)."""
    import matplotlib.backends.backend_agg  # savefig's PNG canvas
    import matplotlib.figure  # noqa: F401


MAX_POINTS = 4000  # per plotted line: more is invisible at figure size and slow to draw


def _thin(*arrays):
    n = len(arrays[0])
    step = max(1, n // MAX_POINTS)
    return [a[::step] for a in arrays]


def _save(fig, path: Path, fmt: str) -> None:
    with atomic_path(path) as tmp:  # a reader never sees half a figure
        fig.savefig(tmp, format=fmt)


def _legend(ax, **kw) -> None:
    """A legend where something is labelled (matplotlib warns on an empty one, and the user saw it)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


FIGURE_STEMS = ("trajectory", "velocity_errors")  # the files write_figures may write, FMT aside


def write_figures(scenes: list[Scene], out_dir: str | Path, fmt: str = "png") -> list[str]:
    """``trajectory.FMT`` and ``velocity_errors.FMT`` in ``out_dir`` (one column per scene)."""
    out = Path(out_dir)
    written = []
    n = len(scenes)
    fig = _figure(figsize=(5.0 * n, 4.8))
    axes = fig.subplots(1, n, squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        if scene.reference is not None:
            ax.plot(*_thin(scene.reference.x, scene.reference.y), "--", color="0.6", lw=1.5, label="reference")
        for name, style in (("ground_truth", "k-"), ("fused", "g-"), ("wheel_odom", "-")):
            if name in scene.paths:
                p = scene.paths[name]
                ax.plot(*_thin(p.x, p.y), style, lw=1.0, label=name.replace("_", " "))
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(scene.name)
        ax.grid(alpha=0.3)
        if not ax.lines:  # a log with no pose source (an IMU alone): say so instead of an empty frame
            ax.text(0.5, 0.5, "no pose source to draw", ha="center", va="center", transform=ax.transAxes)
        _legend(ax, loc="best", fontsize=8)
    fig.tight_layout()
    path = out / f"trajectory.{fmt}"
    _save(fig, path, fmt)
    written.append(str(path))

    have = [s for s in scenes if "errors/velocity" in s.series]
    if have:
        fig = _figure(figsize=(8.0, 5.5))
        axes = fig.subplots(2, 1, sharex=True)
        for scene in have:
            s = scene.series["errors/velocity"]
            t = (s.t_ns - (scene.controller_start_ns or scene.start_ns)) / 1e9
            tt, v0, v1 = _thin(t, s.values[:, 0], s.values[:, 1])
            axes[0].plot(tt, v0, lw=0.9, label=scene.name)
            axes[1].plot(tt, v1, lw=0.9, label=scene.name)
        axes[0].set_ylabel("v error (m/s)")
        axes[1].set_ylabel("omega error (rad/s)")
        axes[1].set_xlabel("time since the controller start (s)")
        for ax in axes:
            ax.grid(alpha=0.3)
            _legend(ax, loc="best", fontsize=8)
            ax.axhline(0.0, color="0.5", lw=0.6)
        fig.tight_layout()
        path = out / f"velocity_errors.{fmt}"
        _save(fig, path, fmt)
        written.append(str(path))
    return written


def write_sweep_figure(results, parameters: list[str], metric: str, path: str | Path) -> str | None:
    """``metric`` against each numeric swept parameter (one panel each): every task as a dot, the
    mean over the other parameters and the logs as a line. None when nothing numeric was swept."""
    import numpy as np
    import pandas as pd

    if metric not in results:
        return None
    ok = results[results["error"].isna()] if "error" in results else results
    numeric = [p for p in parameters if p in ok and pd.api.types.is_numeric_dtype(ok[p]) and ok[p].nunique() > 1]
    if not numeric:
        return None
    fig = _figure(figsize=(4.2 * len(numeric), 3.6))
    axes = fig.subplots(1, len(numeric), squeeze=False)[0]
    for ax, name in zip(axes, numeric, strict=True):
        x, y = ok[name].to_numpy(float), ok[metric].to_numpy(float)
        ax.plot(x, y, "o", ms=3, alpha=0.4, color="0.4", label="tasks")
        mean = ok.groupby(name)[metric].mean()
        ax.plot(mean.index.to_numpy(float), mean.to_numpy(float), "-o", color="C0", lw=1.5, label="mean")
        if np.all(x > 0) and x.max() / x.min() >= 100:
            ax.set_xscale("log")
        ax.set_xlabel(name)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
        _legend(ax, loc="best", fontsize=8)
    fig.tight_layout()
    _save(fig, Path(path), Path(path).suffix.lstrip(".") or "png")
    return str(path)


def write_error_figure(ev, path: str | Path, fmt: str | None = None) -> str:
    """An APE / RPE figure: the error over time, and both trajectories from above (in the plane of the
    projection, else x-y) with the estimate coloured by its error. ``ev``: a metrics ``Evaluation``."""

    path = Path(path)
    fmt = fmt or (path.suffix.lstrip(".").lower() or "png")
    if fmt not in (*FORMATS, "svg"):
        from ddr_replay.errors import UsageError

        raise UsageError(f"`plot` {path}: the suffix picks the format; use .png, .pdf or .svg")
    err = ev.errors
    unit = f" ({err.unit})" if err.unit else ""
    label = f"{err.metric.upper()} {err.relation}{unit}"
    fig = _figure(figsize=(11.0, 4.6), layout="constrained")
    ax_t, ax_xy = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.4, 1.0]})
    t0 = ev.est.t_s[0] if len(ev.est) else 0.0
    t = err.t_s - t0
    ax_t.plot(*_thin(t, err.errors), lw=0.9, color="tab:blue", label=label)
    s = err.stats
    for value, name, style in ((s.rmse, "rmse", "-"), (s.median, "median", "--"), (s.mean, "mean", ":")):
        ax_t.axhline(value, color="tab:red", ls=style, lw=1.0, label=f"{name} {value:.4g}")
    ax_t.set_xlabel("time since the first associated estimate (s)")
    ax_t.set_ylabel(label)
    _legend(ax_t, loc="upper right", fontsize=8)
    ax_t.grid(alpha=0.3)
    plane = ev.settings.project_to_plane or "xy"
    i, j = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}[plane]
    ax_xy.plot(*_thin(ev.ref.position[:, i], ev.ref.position[:, j]), "--", color="0.5", lw=1.0, label="reference")
    # an RPE value belongs to the second pose of its pair
    pos = ev.est.position if err.metric == "ape" else ev.est.position[err.pair_index[:, 1]]
    px, py, c = _thin(pos[:, i], pos[:, j], err.errors)
    sc = ax_xy.scatter(px, py, c=c, s=4, cmap="viridis", label="estimate")
    fig.colorbar(sc, ax=ax_xy, label=label)
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel(f"{'xyz'[i]} (m)")
    ax_xy.set_ylabel(f"{'xyz'[j]} (m)")
    _legend(ax_xy, loc="best", fontsize=8)
    ax_xy.set_title(f"{ev.dimension}; alignment {ev.alignment.method}", fontsize=9)
    _save(fig, path, fmt)
    return str(path)
