"""The console script builds only the invoked command (typer reads every command's signature when it
builds the CLI): what a user sees must be what the whole app shows."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from cli.main import COMMANDS, app, app_for, global_flags_first

runner = CliRunner()


def _both(args: list[str]):
    args = global_flags_first(args)
    whole, alone = runner.invoke(app, args), runner.invoke(app_for(args), args)
    return whole, alone


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_each_command_alone_shows_the_same_help(name):
    whole, alone = _both([name, "-h"])
    assert whole.exit_code == alone.exit_code == 0
    assert alone.output == whole.output
    assert app_for([name, "-h"]) is not app


@pytest.mark.parametrize(
    "args",
    [
        ["ekf"],  # a missing argument
        ["-q", "ekf", "--no-such-flag", "x.bag"],  # an unknown option
        ["ekf", "x.bag", "-q", "--engine"],  # an option without its value, -q after the command
        ["run", "-v", "--help"],
    ],
)
def test_usage_errors_read_the_same(args):
    whole, alone = _both(args)
    assert (alone.exit_code, alone.output) == (whole.exit_code, whole.output)


@pytest.mark.parametrize("args", [[], ["-h"], ["--version"], ["-q", "--version", "ekf"], ["nosuch"], ["-h", "ekf"]])
def test_anything_but_a_command_after_global_flags_gets_the_whole_app(args):
    assert app_for(global_flags_first(args)) is app
