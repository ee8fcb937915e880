"""Bad inputs, whatever they are, end in one line on stderr naming the option or file (exit 2), or a
failed check (exit 1): never a traceback, never a silent exit 0 (docs/architecture.md section 4).

Each case runs the console script in a subprocess, as a user would; the cases run concurrently (one
module-scoped pool), so the table can grow without the suite's time growing with it."""

from __future__ import annotations

import concurrent.futures
import os
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from cli.main import app
from tests.helpers import write_create3_log

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_logs" / "create3_fbl_smooth"  # read-only

BOMB = "".join(
    f"{a}: &{a} [{', '.join([f'*{p}'] * 9 if p else ['x'] * 9)}]\n"
    for p, a in zip(["", "a", "b", "c", "d", "e", "f", "g"], "abcdefgh", strict=True)
)

FILES = {
    "big_grid.yaml": "grid:\n"
    + "".join(
        f"  ekf.process_noise.{s}: [{', '.join(str(0.01 * k) for k in range(1, 11))}]\n"
        for s in ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy")
    ),
    "string_grid.yaml": "grid:\n  controller.eta: [fast]\n",
    "rank_grid.yaml": "grid:\n  controller.eta: [0.1]\nrank: bogus\n",
    "ok_grid.yaml": "grid:\n  controller.eta: [0.1]\n",
    "freq.toml": '[ekf]\nfrequency = "fast"\n[[ekf.sensor]]\nrole = "wheel_odom"\nfuse = ["vx"]\n',
    "noise.toml": '[ekf]\nprocess_noise = -1\n[[ekf.sensor]]\nrole = "wheel_odom"\nfuse = ["vx"]\n',
    "scale.yaml": "ekf:\n  sensor:\n    - {role: wheel_odom, fuse: [vx], covariance: {scale: .nan}}\n",
    "deep.yaml": "a: " + "[" * 500 + "]" * 500 + "\n",
    "deep.toml": "a = " + "[" * 500 + "]" * 500 + "\n",
    "bomb.yaml": BOMB,
    "rl_nan.yaml": "ekf_node:\n  ros__parameters:\n    frequency: .nan\n    odom0: /odom\n"
    "    odom0_config: [false, false, false, false, false, false, true, false, false, false, false, false,"
    " false, false, false]\n",
    "fmt.toml": '[run]\nfigure_format = "bmp"\n',
    "ref.toml": "[run]\nreference = 5\n",
    "refnan.toml": '[run]\nreference = "circle:0,0,nan,1"\n',
    "gain.toml": '[controller]\nk1 = "x"\n',
    "steady.toml": "[metrics]\nsteady_from = nan\n",
    "nan_metric_grid.yaml": "grid:\n  metrics.steady_from: [.nan]\n",
    "fault_grid.yaml": "grid:\n  fault: ['vo:noise:-1']\n",
    "floor_grid.yaml": "points:\n  - {simulate.floor: lava}\n",
    "dup_grid.yaml": "grid:\n  ekf.process_noise.vx: [0.05, 0.05]\n",
    "zz_fault_grid.yaml": "points:\n  - {fault: 'zz:drop:1-2'}\n",
    "mixed_grid.yaml": "grid:\n  ekf.sensor.vo.covariance_scale: ['10', 10]\n",
    "text_flag_grid.yaml": "grid:\n  ekf.sensor.vo.enabled: ['false']\n",
    "empty.tum": "",
    "huge.tum": "".join(f"{t}.0 1e308 0 0 0 0 0 1\n" for t in range(5)),
    "ok.tum": "".join(f"{t}.0 {t} 0 0 0 0 0 1\n" for t in range(5)),
    "topic.yaml": "ekf:\n  sensor:\n    - {topic: .nan, fuse: [vx]}\n",
    "vo_only.yaml": "ekf:\n  sensor:\n    - {role: visual_odom, fuse: [vx], name: camera}\n",
    "two_ekfs.toml": '[run]\nekf_preset = "paper"\nekf_config = "noise.toml"\n',
}

# (args, exit code, fragment of the message). {log}: a small log written here; {sample}: a sample log
# (read-only); {tmp}: a folder for outputs and the files above.
CASES = [
    # a static transform that does not parse, on every command that fuses (view noted it away once)
    *(
        ([*cmd, "--static-tf", "base_link imu 0 0 nan 0 0 0"], 2, "--static-tf 'base_link imu 0 0 nan 0 0 0'")
        for cmd in (
            ["ekf", "{sample}", "--preset", "paper"],
            ["run", "{sample}", "-o", "{tmp}/st_run"],
            ["metrics", "{sample}"],
            ["control", "{sample}"],
            ["view", "{sample}", "--save", "{tmp}/st.rrd"],
            ["ape", "{sample}", "/ground_truth", "EKF"],
            ["rpe", "{sample}", "/ground_truth", "EKF"],
            ["scan-odom", "{sample}", "-o", "{tmp}/st.tum"],
        )
    ),
    (["metrics", "{sample}", "--steady-from", "nan"], 2, "--steady-from nan"),
    (["metrics", "{sample}", "--steady-from", "inf"], 2, "--steady-from inf"),
    (["metrics", "{sample}", "--tolerance", "-1"], 2, "--tolerance -1"),
    (["metrics", "{sample}", "--fail-if", "E_x>nan"], 2, "--fail-if"),
    (["table", "{sample}", "{sample}", "--steady-to", "nan"], 2, "--steady-to nan"),
    (["control", "{log}", "--state", "wheel_odom", "--rate", "nan"], 2, "--rate nan"),
    (["control", "{log}", "--state", "wheel_odom", "--rate", "0"], 2, "--rate 0"),
    (["control", "{log}", "--state", "wheel_odom", "--rate", "-1"], 2, "--rate -1"),
    (["control", "{sample}", "--state", "wheel_odom", "--rate", "1e9"], 2, "more than the 1000000 allowed"),
    (["control", "{log}", "--state", "wheel_odom", "--eta", "0,nan"], 2, "--eta nan"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "k1=abc"], 2, "k1 'abc'"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "rate_hz=0"], 2, "rate_hz 0"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "widths_v=0"], 2, "widths_v 0"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "wheel_base=nan"], 2, "wheel_base nan"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "max_speed=inf"], 2, "max_speed inf"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "max_speed=0"], 2, "max_speed 0"),
    (["control", "{log}", "--state", "wheel_odom", "--set", "k1=a,b"], 2, "k1 'a,b'"),
    (["control", "{log}", "--state", "wheel_odom", "--reference", "circle:0,0,-1,0.5"], 2, "reference.r -1"),
    (["control", "{log}", "--state", "wheel_odom", "--reference", "circle:0,0,1,0"], 2, "reference.omega 0"),
    (["control", "{log}", "--state", "wheel_odom", "--reference", "circle:nan,0,1,1"], 2, "reference.cx nan"),
    (["control", "{log}", "--state", "wheel_odom", "--reference", "figure8:0,0,inf,1"], 2, "reference.a inf"),
    (["control", "{log}", "--role", "cmd_vel=/odom"], 2, "--role cmd_vel=/odom"),
    (["control", "{badscenario}", "--state", "wheel_odom"], 2, "preset 'nope' is unknown"),
    (["ekf", "{log}", "--preset", "paper", "--fault", "vo:noise:-1"], 2, "--fault 'vo:noise:-1'"),
    (["ekf", "{log}", "--preset", "paper", "--fault", "wheel:inflate:nan"], 2, "--fault 'wheel:inflate:nan'"),
    (["ekf", "{log}", "--preset", "paper", "--fault", "wheel:inflate:0"], 2, "--fault 'wheel:inflate:0'"),
    (["ekf", "{log}", "--preset", "paper", "--static-tf", "a b nan 0 0 0 0 0"], 2, "--static-tf"),
    (["ekf", "{log}", "--config", "{tmp}/freq.toml"], 2, "ekf.frequency 'fast'"),
    (["ekf", "{log}", "--config", "{tmp}/noise.toml"], 2, "ekf.process_noise -1"),
    (["ekf", "{log}", "--config", "{tmp}/scale.yaml"], 2, "covariance.scale nan"),
    (["ekf", "{log}", "--config", "{tmp}/deep.yaml"], 2, "nested deeper than"),
    (["ekf", "{log}", "--config", "{tmp}/deep.toml"], 2, "deep.toml"),
    (["ekf", "{log}", "--config", "{tmp}/bomb.yaml"], 2, "alias"),
    (["ekf", "{log}", "--config", "{tmp}/rl_nan.yaml"], 2, "frequency must be a finite number"),
    (["simulate", "-o", "{tmp}/sim1", "--duration", "inf"], 2, "--duration inf"),
    (["simulate", "-o", "{tmp}/sim2", "--seed", "-1"], 2, "--seed -1"),
    (["view", "{log}", "--serve", "--port", "-1"], 2, "--port -1"),
    (["view", "{log}", "--serve", "--port", "70000"], 2, "--port 70000"),
    (["run", "{log}", "--workers", "0", "-o", "{tmp}/r0"], 2, "--workers 0"),
    (["run", "{log}", "--config", "{tmp}/fmt.toml", "-o", "{tmp}/r1"], 2, "run.figure_format 'bmp'"),
    (["run", "{log}", "--config", "{tmp}/ref.toml", "-o", "{tmp}/r2"], 2, "run.reference 5"),
    (["run", "{log}", "--config", "{tmp}/refnan.toml", "-o", "{tmp}/r3"], 2, "reference.r nan"),
    (["run", "{log}", "--config", "{tmp}/gain.toml", "-o", "{tmp}/r4"], 2, "k1 'x'"),
    (["run", "{log}", "--config", "{tmp}/steady.toml", "-o", "{tmp}/r5"], 2, "metrics.steady_from nan"),
    (["run", "{log}", "/no/such/log", "-o", "{tmp}/r6"], 2, "/no/such/log"),
    (["table", "{sample}", "/no/such/log,{sample}"], 2, "/no/such/log"),
    (["sweep", "{log}", "--grid", "{tmp}/big_grid.yaml", "-o", "{tmp}/sw1"], 2, "100000000 points"),
    (["sweep", "{log}", "--grid", "{tmp}/string_grid.yaml", "-o", "{tmp}/sw2"], 2, "eta 'fast'"),
    (["sweep", "{log}", "--grid", "{tmp}/rank_grid.yaml", "-o", "{tmp}/sw3"], 2, "rank: 'bogus'"),
    (
        ["sweep", "{log}", "--grid", "{tmp}/ok_grid.yaml", "-o", "{tmp}/sw4", "--scheduler", "tcp//host:1"],
        2,
        "--scheduler 'tcp//host:1'",
    ),
    (["sweep", "{log}", "--grid", "{tmp}/ok_grid.yaml", "-o", "{tmp}/sw5", "--workers", "0"], 2, "--workers 0"),
    (["info", "{bomblog}"], 0, "metadata.yaml unusable"),
    # issue 14, second campaign. click's own usage errors: one line naming the option, as ours
    (["simulate", "-o", "{tmp}/s1", "--seed", "abc"], 2, "'--seed': 'abc' is not a valid int"),
    (["metrics", "{sample}", "--steady-from", "abc"], 2, "'--steady-from': 'abc'"),
    (["info", "{sample}", "--bogus"], 2, "No such option: --bogus"),
    (["info"], 2, "Missing argument"),
    # an empty value is a mistake, never "the default"
    (["export", "{log}", "--topic", "/odom", "-o", "{tmp}/e.csv", "--format", ""], 2, "--format '': must not be"),
    (["control", "{log}", "--state", "wheel_odom", "--preset", ""], 2, "--preset ''"),
    (["metrics", "{log}", "--preset", "bogus"], 2, "--preset 'bogus': unknown controller preset"),
    (["ekf", "{log}", "--preset", "bogus"], 2, "--preset 'bogus': unknown EKF preset"),
    (["run", "{log}", "--ekf-preset", "bogus", "-o", "{tmp}/ep"], 2, "--ekf-preset 'bogus': unknown EKF preset"),
    (["info", "{log}", "--role", "bogus=/odom"], 2, "--role 'bogus': unknown role"),
    (["metrics", "{sample}", "--truth", ""], 2, "--truth ''"),
    (["sync", "{sample}", "--topics", ","], 2, "--topics ',': names no topic"),
    (["ape", "{tmp}/ok.tum", "{tmp}/ok.tum", "--project-to-plane", " "], 2, "--project-to-plane ' '"),
    # finite but absurd magnitudes overflowed into NaN results with exit 0
    (["control", "{log}", "--state", "wheel_odom", "--set", "m=1e308"], 2, "m 1e+308: must be a finite number"),
    (["control", "{log}", "--state", "wheel_odom", "--reference", "circle:0,0,1,1e308"], 2, "reference.omega"),
    (["ekf", "{log}", "--preset", "paper", "--fault", "wheel:bias:1e308"], 2, "at most 1e+15 in magnitude"),
    (["metrics", "{sample}", "--reference", "circle:0,0.5,1e308,0.5"], 2, "reference.r 1e+308"),
    (["metrics", "{sample}", "--reference", "file:{tmp}/huge.tum"], 2, "huge.tum"),
    (["ape", "{tmp}/huge.tum", "{tmp}/ok.tum"], 2, "exceeds 1e+15 m"),
    (["simulate", "-o", "{tmp}/s2", "--duration", "3", "--vo-failure", "nan-2"], 2, "--vo-failure 'nan-2'"),
    # a failure after the run's end was recorded in the scenario though it never happened
    (["simulate", "-o", "{tmp}/s3", "--duration", "3", "--vo-failure", "30-40"], 2, "--vo-failure 30-40: starts at"),
    # an unknown parameter names the option and what it takes
    (
        ["simulate", "-o", "{tmp}/s4", "--duration", "3", "--set", "foo=1"],
        2,
        "--set: unknown parameter 'foo' (parameters:",
    ),
    (["control", "{log}", "--state", "wheel_odom", "--set", "nosuch=1"], 2, "--set: unknown parameter 'nosuch' (param"),
    (
        ["control", "{log}", "--state", "wheel_odom", "--set", "eta=-1"],
        2,
        "--set: eta -1.0: must be a finite number >= 0",
    ),
    # inputs that are not regular files: a fifo blocked the read forever, a device or /proc a traceback
    (["info", "{tmp}/fifo"], 2, "not a regular file or a folder"),
    (["info", "/dev/null"], 2, "/dev/null: is not a regular file"),
    (["info", "/proc/self/mem"], 2, "/proc/self/mem: cannot be read"),
    (["export", "{tmp}/loop1", "--topic", "/odom", "-o", "{tmp}/l.csv"], 2, "loop of symbolic links"),
    (["ekf", "{log}", "--config", "{tmp}/fifo"], 2, "fifo: is not a regular file"),
    (["metrics", "{sample}", "--reference", "file:{tmp}/fifo"], 2, "fifo: is not a regular file"),
    (["metrics", "{sample}", "--reference", "file:{tmp}/empty.tum"], 2, "empty.tum"),
    (["metrics", "{sample}", "--reference", "file:/proc/self/mem"], 2, "/proc/self/mem: cannot read"),
    # a configuration the user named is checked even where its failure used to be a note
    (["view", "{log}", "--save", "{tmp}/v.rrd", "--ekf-config", "{tmp}/nope.yaml"], 2, "nope.yaml: no such file"),
    # a sweep grid's metric options and faults are checked as the options are
    (["sweep", "{log}", "--grid", "{tmp}/nan_metric_grid.yaml", "-o", "{tmp}/sw6"], 2, "metrics.steady_from nan"),
    (["sweep", "{log}", "--grid", "{tmp}/fault_grid.yaml", "-o", "{tmp}/sw7"], 2, "'vo:noise:-1': a noise standard"),
    (["ekf", "{log}", "--config", "{tmp}/topic.yaml"], 2, "ekf.sensor[0].topic nan: must be a topic name"),
    # a closed loop's settings too, before anything is written (each task failed, after the files)
    (["sweep", "{sample}", "--grid", "{tmp}/floor_grid.yaml", "-o", "{tmp}/sw9"], 2, "simulate.floor 'lava'"),
    # a column of text and numbers crashed writing results.parquet; the text "false" enabled a sensor
    (["sweep", "{sample}", "--grid", "{tmp}/mixed_grid.yaml", "-o", "{tmp}/sw10"], 2, "values of different kinds"),
    (["sweep", "{sample}", "--grid", "{tmp}/zz_fault_grid.yaml", "-o", "{tmp}/sw12"], 2, "no fused sensor 'zz'"),
    (["sweep", "{sample}", "--grid", "{tmp}/dup_grid.yaml", "-o", "{tmp}/sw13"], 2, "repeats point 1: give each"),
    # the training log named through its metadata.yaml (or its storage file) was let through as its own hold-out
    (["tune", "{sample}", "--holdout", "{sample}/metadata.yaml", "-o", "{tmp}/th"], 2, "also a training log"),
    (["sweep", "{sample}", "--grid", "{tmp}/text_flag_grid.yaml", "-o", "{tmp}/sw11"], 2, "'false': must be true or"),
    # a sqlite file of its header only: salvage refuses it in one line (an IndexError before)
    (["info", "--salvage", "{tinydb}"], 2, "not one whole page"),
    # no sensor of the configuration is in the log: each one with the role it looks for, and the option
    (
        ["ekf", "{log}", "--config", "{tmp}/vo_only.yaml"],
        2,
        "the EKF's sensors are camera (role visual_odom); set a role with --role",
    ),
    (["ekf", "{log}", "--preset", "paper", "--node", "ekf_node"], 2, "--node 'ekf_node': names a node of a"),
    # figures draws one run, or two side by side: a third was accepted and drawn over them
    (["figures", "{sample}", "{sample}", "{sample}", "-o", "{tmp}/fig3"], 2, "3 logs: give one, or two"),
    # two EKFs named: one was silently taken (a file that does not exist went unread)
    *(
        ([*cmd, "--ekf-preset", "paper", "--ekf-config", "{tmp}/nope.yaml"], 2, "give either --ekf-config FILE or")
        for cmd in (
            ["run", "{log}", "-o", "{tmp}/two_run"],
            ["control", "{log}"],
            ["ape", "{log}", "/odom", "EKF"],
            ["tune", "{log}", "-o", "{tmp}/two_tune"],
        )
    ),
    (["run", "{log}", "--config", "{tmp}/two_ekfs.toml", "-o", "{tmp}/two"], 2, "run.ekf_preset and run.ekf_config"),
    # a sweep whose every task failed said nothing under -q and exited 0
    (
        ["-q", "sweep", "{tinydb}", "--grid", "{tmp}/ok_grid.yaml", "-o", "{tmp}/sw8", "--workers", "1"],
        2,
        "1 of 1 tasks failed",
    ),
]


def _id(case) -> str:
    return " ".join(case[0][:1] + [a.replace("{", "").replace("}", "") for a in case[0][1:]])[:60]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    for name, text in FILES.items():
        (tmp / name).write_text(text)
    os.mkfifo(tmp / "fifo")
    os.symlink("loop2", tmp / "loop1")
    os.symlink("loop1", tmp / "loop2")
    log = write_create3_log(tmp / "log", "mcap", n=30, scenario={"preset": "create3", "seed": 3})
    badscenario = write_create3_log(tmp / "badscenario", "mcap", n=30, scenario={"preset": "nope"})
    bomblog = write_create3_log(tmp / "bomblog", "sqlite3", n=5)
    tinydb = write_create3_log(tmp / "tinydb", "sqlite3", n=5)
    db = next(tinydb.glob("*.db3"))
    db.write_bytes(db.read_bytes()[:100])
    (bomblog / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  custom_data:\n    " + BOMB.replace("\n", "\n    ") + "\n"
    )
    fill = {"log": log, "sample": SAMPLE, "tmp": tmp, "badscenario": badscenario, "bomblog": bomblog, "tinydb": tinydb}
    env = {**os.environ, "COLUMNS": "200"}
    env.pop("DDR_REPLAY_SCHEDULER", None)

    def one(case):
        args = [a.format(**fill) for a in case[0]]
        proc = subprocess.run(
            [sys.executable, "-m", "cli.main", *args], capture_output=True, text=True, cwd=tmp, env=env, timeout=120
        )
        return proc

    with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip(range(len(CASES)), pool.map(one, CASES), strict=True))


@pytest.mark.parametrize(("index", "case"), list(enumerate(CASES)), ids=[_id(c) for c in CASES])
def test_bad_input(outcomes, index, case):
    _args, code, fragment = case
    proc = outcomes[index]
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == code, (proc.returncode, proc.stderr[-800:])
    if code == 0:
        assert fragment in proc.stdout + proc.stderr
        return
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("ddr-replay: error:")]
    assert len(errors) == 1, proc.stderr
    assert fragment in errors[0], errors[0]


def _commands(group) -> list[list[str]]:
    out = []
    for name, command in sorted(group.commands.items()):
        out.append([name])
        out += [[name, *sub] for sub in _commands(command)] if hasattr(command, "commands") else []
    return out


COMMANDS = _commands(typer.main.get_command(app))


def test_every_command_is_listed():
    assert {"info", "ekf", "control", "metrics", "run", "sweep", "view"} <= {c[0] for c in COMMANDS}


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_help_of_every_command(command):
    result = CliRunner().invoke(app, [*command, "--help"])
    assert result.exit_code == 0, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Usage:" in result.output


@pytest.mark.parametrize(
    "args", [["metrics", str(SAMPLE), "--fail-if", "nosuch>1"], ["table", str(SAMPLE), str(SAMPLE), "--fail-if", "x<1"]]
)
def test_a_gate_on_no_metric_is_refused_before_any_output(args):
    # the whole summary was printed, then the gate refused
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2 and result.stdout == ""
    assert "no metric" in result.stderr and "E_theta" in result.stderr
