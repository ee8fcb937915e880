"""The dependency rules of docs/architecture.md section 2, checked on every module's imports (those
inside functions too), parsed with ``ast``: a new forbidden edge fails here, naming file and line."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Below every stage: any stage may import these; they import only each other.
BASE = {
    "ddr_replay",
    "errors",
    "records",
    "geometry",
    "checks",
    "jsonio",
    "yamlio",
    "outputs",
    "memory",
    "machine",
    "transforms",
    "timebase",
    "scenario",
}

# What each layer may import besides itself and BASE. ``pipeline`` wires the stages; ``cli`` sits on
# it and reaches the stages only through it (``ddr_replay.pipeline`` names their parsers and
# choices). ``simulation`` is the one stage that uses others: its closed loop runs the controller, the
# streaming EKF and (``simulate --room``) the scan odometry of its simulated scans, and writes the log
# that the chain reads back (logs.messages, logs.writer).
ALLOWED: dict[str, set[str]] = {
    "base": set(),
    "logs": set(),
    "estimation": set(),
    "control": set(),
    "metrics": set(),
    "scan_odometry": set(),
    "viz": set(),
    "batch": set(),
    "simulation": {"control", "estimation", "logs", "scan_odometry"},
    "pipeline": {"logs", "estimation", "control", "metrics", "scan_odometry", "viz", "batch", "simulation"},
    "cli": {"pipeline"},
}

# Third-party libraries confined to one place (module path prefixes that may import them).
THIRD_PARTY: dict[str, tuple[str, ...]] = {
    "rosbags": ("ddr_replay.logs",),
    "mcap": ("ddr_replay.logs",),
    "zstandard": ("ddr_replay.logs",),
    "rerun": ("ddr_replay.viz",),
    "matplotlib": ("ddr_replay.viz",),
    "filterpy": ("ddr_replay.estimation.engine_filterpy",),
    "numba": ("ddr_replay.estimation._fast_kernel", "ddr_replay.scan_odometry._kernel"),
    "distributed": ("ddr_replay.batch",),
}


def layer(module: str) -> str | None:
    """The layer of a ``ddr_replay`` or ``cli`` module name (None: not ours)."""
    parts = module.split(".")
    if parts[0] == "cli":
        return "cli"
    if parts[0] != "ddr_replay":
        return None
    name = parts[1] if len(parts) > 1 else "ddr_replay"
    is_module = (ROOT / "ddr_replay" / name).is_dir() or (ROOT / "ddr_replay" / f"{name}.py").is_file()
    return "base" if name in BASE or not is_module else name  # not a module: a name of the package


def modules() -> list[tuple[Path, str]]:
    files = sorted((ROOT / "ddr_replay").rglob("*.py")) + sorted((ROOT / "cli").rglob("*.py"))
    out = []
    for f in files:
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((f, ".".join(parts)))
    return out


def imports(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, imported module) of every import in ``path``, at any depth; ``from X import Y`` counts
    as ``X.Y`` (Y may be a module)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            found += [(node.lineno, f"{source}.{a.name}") for a in node.names]
    return found


def test_the_rules_cover_every_layer():
    layers = {layer(m) for _f, m in modules()}
    assert layers <= set(ALLOWED), f"layers without a rule: {sorted(layers - set(ALLOWED))}"


def test_no_forbidden_import_between_layers():
    bad = []
    for path, module in modules():
        mine = layer(module)
        for line, target in imports(path, module):
            theirs = layer(target)
            if theirs is None or theirs == mine or theirs == "base" or theirs in ALLOWED[mine]:
                continue
            bad.append(f"{path.relative_to(ROOT)}:{line}: {mine} imports {target} ({theirs})")
    assert not bad, "forbidden imports (docs/architecture.md section 2):\n" + "\n".join(bad)


def test_third_party_libraries_stay_in_their_stage():
    bad = []
    for path, module in modules():
        for line, target in imports(path, module):
            top = target.split(".")[0]
            where = THIRD_PARTY.get(top)
            if where is not None and not any(module == w or module.startswith(w + ".") for w in where):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {module} imports {top} (only {', '.join(where)})")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    ("source", "target", "allowed"),
    [
        ("ddr_replay.estimation.replay", "ddr_replay.pipeline.log_roles", False),
        ("ddr_replay.estimation.replay", "ddr_replay.logs.tf.TransformBuffer", False),
        ("ddr_replay.control.references", "ddr_replay.logs.log.Log", False),
        ("ddr_replay.scenario.native", "ddr_replay.logs.roles.ROLES", False),
        ("ddr_replay.estimation.replay", "ddr_replay.transforms.TransformBuffer", True),
        ("ddr_replay.simulation.simulator", "ddr_replay.logs.writer.LogWriter", True),
        ("ddr_replay.pipeline.fusion", "ddr_replay.estimation.replay_ekf", True),
        ("ddr_replay.metrics.table", "cli.render", False),
        ("cli.measuring", "ddr_replay.metrics.gates.parse_gate", False),
        ("cli.options", "ddr_replay.logs.ReadOptions", False),
        ("cli.measuring", "ddr_replay.pipeline.parse_gate", True),
        ("cli.errors", "ddr_replay.errors.DdrReplayError", True),
    ],
)
def test_the_rule_table_judges_known_edges(source, target, allowed):
    mine, theirs = layer(source), layer(target)
    assert (theirs == mine or theirs == "base" or theirs in ALLOWED[mine]) is allowed


def test_every_name_the_pipeline_offers_resolves():
    """The names of ``ddr_replay.pipeline`` load on first use, from a table of strings: each one
    listed must import (a typo would fail only when a command first asks for it)."""
    import ddr_replay.pipeline as pipeline

    missing = [name for name in pipeline.__all__ if not hasattr(pipeline, name)]
    assert not missing, missing
    assert set(pipeline.__all__) == set(pipeline._HOME)


def test_every_command_has_its_library_function():
    """Every command can be run from Python without the CLI: ``pipeline`` names a function for each
    (``run`` is ``run_one``/``run_many``; ``ape`` and ``rpe`` share ``evaluating.evaluate``)."""
    import ddr_replay.pipeline as pipeline
    from cli.main import COMMANDS
    from ddr_replay.pipeline import evaluating

    other = {"run": pipeline.run_one, "ape": evaluating.evaluate, "rpe": evaluating.evaluate}
    missing = [c for c in COMMANDS if not callable(other.get(c) or getattr(pipeline, c.replace("-", "_"), None))]
    assert not missing, missing
