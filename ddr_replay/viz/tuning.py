"""The convergence figure of ``ddr-replay tune``: each trial's objective and the best so far."""

from __future__ import annotations

from pathlib import Path

from ddr_replay.viz.figures import _figure, _save


def write_convergence_figure(trials, objective: str, path: str | Path) -> str:
    """``trials``: a table with ``trial``, ``objective`` and ``best_so_far`` columns."""
    import numpy as np

    fig = _figure(figsize=(6.4, 3.8))
    ax = fig.subplots()
    y = trials["objective"].to_numpy(float)
    ok = np.isfinite(y)
    ax.plot(trials["trial"].to_numpy()[ok], y[ok], "o", ms=3, alpha=0.5, color="0.4", label="trial")
    ax.step(
        trials["trial"].to_numpy(),
        trials["best_so_far"].to_numpy(float),
        where="post",
        color="C0",
        lw=1.8,
        label="best so far",
    )
    if ok.any() and np.all(y[ok] > 0) and y[ok].max() / y[ok].min() >= 20:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(objective)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    _save(fig, Path(path), "png")
    return str(path)
