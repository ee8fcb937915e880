"""Library messages name Python parameters; the CLI shows the same message with its flags."""

from __future__ import annotations

import inspect

import pytest

from cli.flags import as_flags, command_flags
from ddr_replay.errors import UsageError
from ddr_replay.logs import open_log
from tests.helpers import write_create3_log


def test_from_python_a_message_names_the_parameter_not_a_flag(tmp_path):
    log = write_create3_log(tmp_path / "log", "mcap", n=10)
    with open_log(log) as lg, pytest.raises(UsageError) as err:
        lg.read("/odom", time="sideways")
    assert err.value.message == "`time` 'sideways': choose header or log"


def test_a_command_shows_its_flags():
    import cli.measuring
    import cli.reading

    metrics = inspect.unwrap(cli.measuring.metrics)
    flags = command_flags(metrics)
    # a parameter named otherwise than its flag is found under both names
    assert flags["alignment"] == flags["align"] == "--align"
    assert as_flags("`time_offsets` /x=1: no topic /x; check `max_gap` and `role`", metrics) == (
        "--time-offset /x=1: no topic /x; check --max-gap and --role"
    )
    # not an option of this command: the plain word
    assert as_flags("`t_start` 5 is after `t_end` 3", metrics) == "t_start 5 is after t_end 3"
    export = inspect.unwrap(cli.reading.export)
    assert as_flags("`fmt` 'xls': choose one of csv", export) == "--format 'xls': choose one of csv"


def test_a_plural_or_a_unit_in_the_python_name_still_finds_the_flag():
    import cli.control

    simulate = inspect.unwrap(cli.control.simulate)
    assert as_flags("`duration_s` inf: must be finite; `delays` /imu=9", simulate) == (
        "--duration inf: must be finite; --delay /imu=9"
    )
    assert as_flags("`overrides` 'k1': write KEY=VALUE; `out_dir`", simulate) == "--set 'k1': write KEY=VALUE; -o"
