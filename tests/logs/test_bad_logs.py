"""Logs that are damaged, odd or empty: honest salvage accounting, one undecodable message skipped
not a whole topic, valid MCAP files with foreign encodings not called damaged, and one-line errors
(exit 2) where nothing can be read."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from ddr_replay.errors import LogDamagedError
from ddr_replay.logs import ReadOptions, open_log
from tests.helpers import T0, write_create3_log

ROOT = Path(__file__).resolve().parents[2]


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cli.main", *map(os.fsdecode, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        errors="backslashreplace",
    )


def one_line_error(proc, *words):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ddr-replay: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


def _corrupt_chunks(path: Path, chunks) -> Path:
    """Garble the middle of the given (1-based) chunks of a ROS 1 bag; the index at the end stays."""
    data = bytearray(path.read_bytes())
    starts, pos = [], 0
    while (pos := data.find(b"op=\x05", pos + 1)) != -1:
        starts.append(pos)
    for k in chunks if chunks != "all" else range(1, len(starts) + 1):
        for j in range(starts[k - 1] + 300, starts[k - 1] + 360):
            data[j] ^= 0x5A
    path.write_bytes(bytes(data))
    return path


@pytest.fixture
def test2(shared_data, tmp_path):
    """robot_localization's test2.bag (bz2 chunks), copied into tmp_path to be damaged there."""
    path = tmp_path / "test2.bag"
    path.write_bytes((shared_data / "robot_localization" / "test2.bag").read_bytes())
    return path


def test_salvage_counts_what_a_corrupt_chunk_lost(test2):
    _corrupt_chunks(test2, [3])
    one_line_error(cli("info", test2), "--salvage")
    with open_log(test2, ReadOptions(salvage=True)) as log:
        log.topics()  # the damage shows when the chunks are read
        (note,) = log.salvage_notes
        n = log.message_count
    assert 0 < n < 6121  # 3060 odometry + 3061 IMU messages in the whole bag
    assert f"recovered {n} of 6121 messages" in note and "no damage met" not in note and "chunk 3" in note


def test_salvage_that_recovers_nothing_is_an_error(test2):
    _corrupt_chunks(test2, "all")
    with (
        pytest.raises(LogDamagedError, match="recovered no message"),
        open_log(test2, ReadOptions(salvage=True)) as log,
    ):
        log.topics()
    one_line_error(cli("info", test2, "--salvage"), "recovered no message")


def test_truncated_sqlite_salvage_says_the_file_is_cut(tmp_path):
    folder = write_create3_log(tmp_path / "s", "sqlite3", n=200)
    db = next(folder.glob("*.db3"))
    data = db.read_bytes()
    db.write_bytes(data[: len(data) // 3])
    with open_log(folder, ReadOptions(salvage=True)) as log:
        (note,) = log.salvage_notes
    assert "file cut short" in note and "no damage met" not in note


def _cut_bag(tmp_path):
    """A ROS 1 bag cut at 80 %: --salvage reads what precedes the cut."""
    bag = write_create3_log(tmp_path / "cut.bag", "rosbag1", n=120, scenario={"preset": "create3", "seed": 1})
    data = bag.read_bytes()
    bag.write_bytes(data[: int(len(data) * 0.8)])
    return bag


def test_salvaged_run_records_it_and_repeats(tmp_path):
    bag = _cut_bag(tmp_path)
    out = tmp_path / "out"
    proc = cli("-q", "run", bag, "--salvage", "-o", out, "--no-recording", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    config = json.loads((out / "config.json").read_text())
    assert config["run"]["salvage"] is True
    report = (out / "report.md").read_text()
    assert "SALVAGED" in report and "--salvage" in report.split("Repeat this run exactly:")[1]
    again = cli(
        "-q", "run", bag, "--config", out / "config.json", "-o", tmp_path / "again", "--no-recording", "--no-figures"
    )
    assert again.returncode == 0, again.stderr
    assert json.loads((tmp_path / "again" / "config.json").read_text())["run"]["salvage"] is True


def test_one_undecodable_message_is_skipped_with_salvage(tmp_path):
    folder = write_create3_log(tmp_path / "u", "sqlite3", n=30)
    db = next(folder.glob("*.db3"))
    con = sqlite3.connect(db)
    (topic_id,) = con.execute("SELECT id FROM topics WHERE name = '/odom'").fetchone()
    (row,) = con.execute(
        "SELECT id FROM messages WHERE topic_id = ? ORDER BY id LIMIT 1 OFFSET 7", (topic_id,)
    ).fetchone()
    con.execute("UPDATE messages SET data = substr(data, 1, 40) WHERE id = ?", (row,))
    con.commit()
    con.close()
    one_line_error(cli("export", folder, "--topic", "/odom", "-o", tmp_path / "a.csv"), "/odom", "--salvage")
    with open_log(folder, ReadOptions(salvage=True)) as log:
        odom = log.read("/odom")
        assert len(odom) == 29
        assert log.skipped_messages == {"/odom": 1}
        assert any("1 of 30 messages do not decode" in p for p in log.problems)


@pytest.mark.parametrize(
    ("column", "value"), [("data", "'hello'"), ("data", "NULL"), ("timestamp", "'abc'"), ("timestamp", "1.5e300")]
)
def test_rows_of_another_sqlite_type_are_damage(tmp_path, column, value):
    # sqlite's columns take any type: a text payload or a real timestamp crashed info and ekf
    folder = write_create3_log(tmp_path / "t", "sqlite3", n=30)
    db = next(folder.glob("*.db3"))
    con = sqlite3.connect(db)
    if value == "NULL":  # rosbag2 declares data NOT NULL: a table without the constraint
        con.executescript(
            "CREATE TABLE m2 AS SELECT * FROM messages; DROP TABLE messages; ALTER TABLE m2 RENAME TO messages;"
        )
    con.execute(
        f"UPDATE messages SET {column} = {value} WHERE id IN (SELECT id FROM messages WHERE topic_id = "
        "(SELECT id FROM topics WHERE name = '/odom') ORDER BY id LIMIT 2)"
    )
    con.commit()
    con.close()
    words = ("messages whose timestamp is not an integer or whose data is not a blob", "--salvage")
    for command in (("info", folder), ("ekf", folder, "--preset", "paper"), ("export", folder, "--topic", "/odom")):
        one_line_error(cli(*command, *(["-o", tmp_path / "o.csv"] if command[0] == "export" else [])), *words)
    with open_log(folder, ReadOptions(salvage=True)) as log:
        assert len(log.read("/odom")) == 28
        assert any("2 messages left out" in n for n in log.salvage_notes)


def test_metadata_naming_a_file_twice_or_not_a_list(tmp_path):
    # a storage file named twice in relative_file_paths was read twice: every message fused twice
    import yaml

    folder = write_create3_log(tmp_path / "d", "sqlite3", n=30)
    meta_path = folder / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = info["relative_file_paths"] * 2
    meta_path.write_text(yaml.safe_dump(meta))
    with open_log(folder) as log:
        assert len(log.read("/odom")) == 30
        assert any("more than once; reading it once" in p for p in log.problems)
    for key in ("relative_file_paths", "topics_with_message_count"):  # a number where a list goes
        meta = yaml.safe_load(meta_path.read_text())
        meta["rosbag2_bagfile_information"][key] = 5
        meta_path.write_text(yaml.safe_dump(meta))
        proc = cli("info", folder)
        assert proc.returncode == 0 and "Traceback" not in proc.stderr
        assert f"metadata.yaml {key} is not a list (int)" in proc.stdout


def test_metadata_saying_compressed_messages_that_are_not(tmp_path):
    # info said "decodes yes" though no message decompressed, and export then failed
    import yaml

    from ddr_replay import pipeline

    folder = write_create3_log(tmp_path / "c", "sqlite3", n=10)
    meta_path = folder / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["rosbag2_bagfile_information"].update(compression_mode="message", compression_format="zstd")
    meta_path.write_text(yaml.safe_dump(meta))
    odom = {t["name"]: t for t in pipeline.info(folder)["topics"]}["/odom"]
    assert odom["decodable"] is False and "first message does not decompress" in odom["problem"]
    one_line_error(cli("export", folder, "--topic", "/odom", "-o", tmp_path / "o.csv"), "/odom", "decompress")


def test_a_message_that_does_not_decompress_is_damage_named_by_topic(tmp_path):
    """A per-message compressed bag (the sample log's zstd) whose /odom message 8 is not a zstd frame."""
    import shutil

    folder = tmp_path / "z"
    shutil.copytree(ROOT / "sample_logs" / "create3_fbl_smooth", folder)
    db = next(folder.glob("*.db3"))
    con = sqlite3.connect(db)
    (topic_id,) = con.execute("SELECT id FROM topics WHERE name = '/odom'").fetchone()
    (n,) = con.execute("SELECT count(*) FROM messages WHERE topic_id = ?", (topic_id,)).fetchone()
    (row,) = con.execute(
        "SELECT id FROM messages WHERE topic_id = ? ORDER BY id LIMIT 1 OFFSET 7", (topic_id,)
    ).fetchone()
    con.execute("UPDATE messages SET data = ? WHERE id = ?", (b"\x00not a zstd frame" * 4, row))
    con.commit()
    con.close()
    proc = cli("export", folder, "--topic", "/odom", "-o", tmp_path / "a.csv")
    one_line_error(proc, "/odom", "does not decompress", "--salvage")
    assert not (tmp_path / "a.csv").exists()
    with open_log(folder, ReadOptions(salvage=True)) as log:
        assert len(log.read("/odom")) == n - 1
        assert log.skipped_messages == {"/odom": 1}
        assert any(f"1 of {n} messages do not decompress" in p for p in log.problems)


def _mcaps(tmp_path):
    from mcap.writer import Writer
    from mcap_ros2.writer import Writer as Ros2Writer

    plain = tmp_path / "json.mcap"
    with plain.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema(name="Point", encoding="jsonschema", data=b'{"type": "object"}')
        cid = w.register_channel(topic="/points", message_encoding="json", schema_id=sid)
        for i in range(5):
            w.add_message(cid, log_time=T0 + i, publish_time=T0 + i, data=json.dumps({"x": i}).encode())
        w.finish()
    mixed = tmp_path / "mixed.mcap"
    with mixed.open("wb") as f:
        rw = Ros2Writer(f)
        string = rw.register_msgdef("std_msgs/msg/String", "string data")
        empty = rw.register_msgdef("test_msgs/msg/Empty", "")
        for i in range(5):
            rw.write_message(
                topic="/chatter", schema=string, message={"data": f"hi {i}"}, log_time=T0 + i, publish_time=T0 + i
            )
            rw.write_message(topic="/empty", schema=empty, message={}, log_time=T0 + i, publish_time=T0 + i)
        ps = rw._writer.register_schema(name="foo.Bar", encoding="protobuf", data=b"\x0a\x03abc")
        pc = rw._writer.register_channel(topic="/proto", message_encoding="protobuf", schema_id=ps)
        for i in range(3):
            rw._writer.add_message(pc, log_time=T0 + 10 + i, publish_time=T0 + 10 + i, data=b"\x08\x01")
        rw.finish()
    return plain, mixed


def test_foreign_encodings_are_undecodable_topics_not_damage(tmp_path):
    plain, mixed = _mcaps(tmp_path)
    for path in (plain, mixed):
        proc = cli("info", path, "--json")
        assert proc.returncode == 0, proc.stderr
        topics = {t["name"]: t for t in json.loads(proc.stdout)["topics"]}
        for name, encoding in (("/points", "json"), ("/proto", "protobuf")):
            if name in topics:
                assert not topics[name]["decodable"] and f"encoding {encoding}" in topics[name]["problem"]
    with open_log(mixed) as log:
        assert log.topics()["/chatter"].decodable and log.topics()["/empty"].decodable
        assert len(log.read("/empty")) == 5 and len(log.read("/chatter")) == 5
    with open_log(plain, ReadOptions(salvage=True)) as log:  # an intact plain MCAP: no damage to speak of
        assert "no damage met" in log.salvage_notes[0]


@pytest.fixture
def bad_inputs(tmp_path, shared_data):
    empty = shared_data / "rosbag2" / "empty_bag"  # 0 messages (read in place, never written)
    as_dir = write_create3_log(tmp_path / "as_dir", "sqlite3", n=3)
    db = next(as_dir.glob("*.db3"))
    db.unlink()
    db.mkdir()
    broken = write_create3_log(tmp_path / "broken", "sqlite3", n=3)
    db = next(broken.glob("*.db3"))
    db.unlink()
    db.symlink_to(tmp_path / "nowhere.db3")
    odd = Path(os.fsdecode(bytes(tmp_path) + b"/odd\xff"))
    odd.mkdir()
    garbage = odd / "log.mcap"
    garbage.write_bytes(b"not a log" * 10)
    return {"empty": empty, "as_dir": as_dir, "broken": broken, "odd": garbage}


@pytest.mark.parametrize(
    "command",
    [
        ["info"],
        ["ekf", "--preset", "paper"],
        ["run", "-o", "{tmp}/out", "--no-recording", "--no-figures"],
        ["export", "--topic", "/odom", "-o", "{tmp}.csv"],
        ["metrics"],
    ],
)
def test_unreadable_inputs_are_one_line_errors(bad_inputs, tmp_path, command):
    # a path that is not UTF-8 is refused at the boundary, as an output's is: it would come back in
    # reports, summaries and "repeat this run" commands, which are UTF-8 text
    words = {
        "as_dir": ["is a folder"],
        "broken": ["broken symbolic link"],
        "odd": ["odd\\udcff", "not valid UTF-8"],
        "empty": ["no"],
    }
    for name, path in bad_inputs.items():
        if name == "empty" and command == ["info"]:
            proc = cli("info", path)
            assert proc.returncode == 0 and "0 messages" in proc.stdout  # an empty log is a fact to report
            continue
        args = [a.format(tmp=tmp_path / f"{name}_out") for a in command]
        one_line_error(cli(args[0], path, *args[1:]), *words[name])


def test_salvage_reaches_ekf_outputs_and_sweep(tmp_path):
    from ddr_replay import pipeline
    from ddr_replay.pipeline.run_config import RunConfig

    bag = _cut_bag(tmp_path)
    out = tmp_path / "ekf"
    proc = cli("-q", "ekf", bag, "--preset", "paper", "--salvage", "-o", out)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["salvaged"] and any(n.startswith("salvaged (read with --salvage)") for n in summary["notes"])
    assert json.loads((out / "config.json").read_text())["salvage"] is True
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  ekf.sensor.vo.enabled: [true]\n")
    result = pipeline.sweep([bag], grid, tmp_path / "sweep", base=RunConfig(salvage=True), workers=1)
    assert result["failed"] == 0, result
    assert any("read with --salvage" in n for n in result["notes"])
    assert "Salvaged logs" in (tmp_path / "sweep" / "summary.md").read_text()


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_scenario_that_is_not_json_is_a_problem_known_at_opening(tmp_path, storage):
    """The scenario text a generated log carries is read once, when the log opens: a broken one is
    None and one problem, whether or not anybody asks for the scenario, and asking changes nothing."""
    from ddr_replay.logs.log import SCENARIO_KEY
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    path = tmp_path / "log"
    with LogWriter(path, storage=storage, custom_data={SCENARIO_KEY: '{"preset": '}) as w:
        w.write("/cmd_vel", T0, MessageFactory(w.ts).twist((0.1, 0.0, 0.0), (0.0, 0.0, 0.2)))
    with open_log(path) as log:
        found = [p for p in log.problems if "scenario in the log" in p]
        assert len(found) == 1 and found[0].endswith("; ignored"), log.problems
        before = log.problems
        assert log.scenario is None and log.scenario is None
        assert log.problems == before


def test_sweep_with_a_salvaged_runs_config_reads_with_salvage(tmp_path):
    """`sweep --config RUN/config.json` of a run read with --salvage reads its logs with --salvage too
    (the CLI, as a user repeats it; without it the cut bag is refused)."""
    bag = _cut_bag(tmp_path)
    run = tmp_path / "run"
    proc = cli("-q", "run", bag, "--salvage", "-o", run, "--no-recording", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  ekf.sensor.vo.enabled: [true]\n")
    one_line_error(  # sweep has no --salvage: the base run configuration's salvage setting
        cli("-q", "sweep", bag, "--grid", grid, "-o", tmp_path / "plain", "--workers", "1"), "; salvage reads"
    )
    proc = cli("sweep", bag, "--grid", grid, "--config", run / "config.json", "-o", tmp_path / "sw", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "Salvaged logs" in (tmp_path / "sw" / "summary.md").read_text()


def test_a_record_length_beyond_memory_is_damage(tmp_path):
    """A ROS 1 bag whose first record header claims 4 GiB: under a 3 GB address-space limit the
    reader's buffer for it cannot be had, which is the file's damage (a MemoryError traceback before)."""
    import resource
    import struct

    bag = write_create3_log(tmp_path / "b.bag", "rosbag1", n=20)
    data = bytearray(bag.read_bytes())
    assert data.startswith(b"#ROSBAG V2.0\n")
    struct.pack_into("<I", data, 13, 0xFFFFFFF0)  # the bag header record's header length
    bad = tmp_path / "bad.bag"
    bad.write_bytes(bytes(data))

    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    cap = 3_000_000_000 if hard == resource.RLIM_INFINITY else min(3_000_000_000, hard)
    if cap < 1_000_000_000:
        pytest.skip(f"the address space here is limited to {hard} bytes: no room to test a 4 GiB request")

    def limit() -> None:  # below the 4 GiB the header asks for, within what this machine allows
        resource.setrlimit(resource.RLIMIT_AS, (cap, hard))

    proc = subprocess.run(
        [sys.executable, "-m", "cli.main", "info", str(bad)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        preexec_fn=limit,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    one_line_error(proc, "bad.bag", "damaged")


def test_an_mcap_without_its_footer_or_closing_magic_is_cut_short(tmp_path):
    """The file's 8-byte magic alone read as an empty log, and a file missing its closing magic as
    whole (exit 0): both are cut short, and --salvage still recovers every message before the cut."""
    whole = (ROOT / "sample_logs" / "create3_fbl_soft.mcap").read_bytes()
    magic_only, no_closing = tmp_path / "magic.mcap", tmp_path / "cut.mcap"
    magic_only.write_bytes(whole[:8])
    no_closing.write_bytes(whole[:-8])
    one_line_error(cli("info", magic_only), "magic.mcap", "ends without a footer", "--salvage")
    one_line_error(cli("info", no_closing), "cut.mcap", "closing magic after the footer is missing")
    with open_log(ROOT / "sample_logs" / "create3_fbl_soft.mcap") as log:
        n = log.message_count
    with open_log(no_closing, ReadOptions(salvage=True)) as log:
        assert log.message_count == n
