"""Property tests of the option and file parsers: whatever the text, they return a checked
value or raise the project's own error (a DdrReplayError: one line, exit 2), nothing else."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ddr_replay import jsonio
from ddr_replay.errors import DdrReplayError
from ddr_replay.estimation.faults import parse_fault
from ddr_replay.metrics.gates import parse_gate
from ddr_replay.pipeline.common import parse_sets, parse_static_tf
from ddr_replay.pipeline.controlling import parse_reference
from ddr_replay.scenario.controller_config import controller_preset, with_overrides
from ddr_replay.yamlio import load_toml, load_yaml

SETTINGS = settings(max_examples=150, deadline=None)
NUMBER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10, 10).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "abc", "", "1.2.3"]),
)


def _only_our_errors(fn, *args):
    try:
        return fn(*args)
    except DdrReplayError:
        return None


@SETTINGS
@given(st.text(max_size=40), st.floats(allow_nan=True, allow_infinity=True))
def test_gate_parse_and_nan_fails(text, actual):
    gate = _only_our_errors(parse_gate, text)
    if gate is not None:
        assert math.isfinite(gate.value)
        if not math.isfinite(actual):
            assert gate.failed({gate.metric: actual}) is not None  # a gate on NaN / inf never passes


@SETTINGS
@given(st.sampled_from(["circle", "line", "figure8", "file", "topic", "x"]), st.lists(NUMBER, max_size=6))
def test_reference(kind, values):
    ref = _only_our_errors(parse_reference, f"{kind}:{','.join(values)}")
    if ref is not None and ref != "fit" and ref.kind == "circle":
        assert ref.r > 0 and ref.omega != 0 and math.isfinite(ref.r) and math.isfinite(ref.cx)


@SETTINGS
@given(
    st.sampled_from(
        [
            "k1",
            "rate_hz",
            "widths_v",
            "wheel_base",
            "max_speed",
            "conversion",
            "eta",
            "reference.r",
            "reference.kind",
            "preset",
            "m",
        ]
    ),
    st.one_of(NUMBER, st.lists(NUMBER, min_size=1, max_size=7).map(",".join), st.text(max_size=10)),
)
def test_set(key, value):
    def apply(item):
        return with_overrides(controller_preset("create3"), parse_sets([item]), where="--set")

    cfg = _only_our_errors(apply, f"{key}={value}")
    if cfg is not None:
        assert all(math.isfinite(v) for v in (cfg.k1, cfg.rate_hz, cfg.wheel_base, cfg.max_speed, cfg.reference.r))
        assert cfg.rate_hz > 0 and cfg.wheel_base > 0 and all(w > 0 for w in cfg.widths_v)


@SETTINGS
@given(
    st.sampled_from(["vo", "wheel", "imu"]),
    st.sampled_from(["drop", "noise", "bias", "inflate", "jump", "x"]),
    st.lists(st.one_of(NUMBER, st.sampled_from(["vx=", "@", "-", ":"])), max_size=5).map("".join),
)
def test_fault(sensor, kind, args):
    fault = _only_our_errors(parse_fault, f"{sensor}:{kind}:{args}")
    if fault is not None:
        assert all(math.isfinite(v) for _n, v in fault.values) and math.isfinite(fault.factor)
        assert fault.kind != "inflate" or fault.factor > 0


@SETTINGS
@given(st.lists(st.one_of(NUMBER, st.sampled_from(["base_link", "imu"])), max_size=9))
def test_static_tf(parts):
    tf = _only_our_errors(parse_static_tf, " ".join(parts))
    if tf is not None:
        assert all(math.isfinite(v) for v in tf[2])


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(
        st.text(max_size=200),
        st.lists(
            st.sampled_from(
                [
                    "a: ",
                    "&x ",
                    "*x ",
                    "[",
                    "]",
                    "{",
                    "}",
                    "- ",
                    "\n",
                    "  ",
                    "1e-9",
                    ", ",
                    "!!python/object ",
                    "2020-13-45",
                    "<<: ",
                    "'",
                    '"',
                ]
            ),
            max_size=60,
        ).map("".join),
    )
)
def test_safe_yaml_loader(text):
    _only_our_errors(load_yaml, text)  # anything else (RecursionError, ValueError, ...) fails the test


@SETTINGS
@given(st.text(max_size=200))
def test_toml_and_json_loaders(text):
    _only_our_errors(load_toml, text)
    _only_our_errors(jsonio.loads, text)


@SETTINGS
@given(
    st.recursive(
        st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(), st.none(), st.text()),
        lambda children: st.lists(children) | st.dictionaries(st.text(), children),
        max_leaves=20,
    )
)
def test_json_output_is_valid_json(value):
    text = jsonio.dumps(value)
    json.loads(text, parse_constant=lambda name: (_ for _ in ()).throw(AssertionError(name)))


def test_integer_options_are_exact_to_their_bounds():
    # the largest allowed seed was refused ("must be an integer in [0, 9223372036854775807]") and seeds
    # beyond 2**53 were rounded, through a float
    from ddr_replay.checks import option
    from ddr_replay.errors import UsageError

    top = 2**63 - 1
    assert option(top, "--seed", low=0, high=top, integer=True) == top
    assert option(str(top - 807), "--seed", low=0, high=top, integer=True) == top - 807
    with pytest.raises(UsageError, match=r"must be an integer in \[0, 9223372036854775807\]"):
        option(top + 1, "--seed", low=0, high=top, integer=True)
    assert option("0.25", "--x") == 0.25
    for text in ("--5", "+-3", "\u00b2"):  # not integers: refused in words, never a ValueError
        with pytest.raises(UsageError, match="must be an integer"):
            option(text, "--seed", low=0, high=top, integer=True)
