"""The launcher's pieces without processes: restart pauses, output that survives its reader, logs followed."""

from __future__ import annotations

import os
import signal

import pytest

from common.bus import MAX_LOG_LINE_CHARS
from services.system.output import LogFollower, Output, tail
from services.system.supervisor import RestartPolicy, _exit_words

pytestmark = pytest.mark.unit


def test_restart_pauses_double_up_to_the_cap():
    policy = RestartPolicy(limit=10, first_delay_s=0.2, max_delay_s=1.0)
    assert [policy.delay(n) for n in range(1, 6)] == pytest.approx([0.2, 0.4, 0.8, 1.0, 1.0])


def test_exits_read_as_words():
    assert _exit_words(-signal.SIGKILL) == "-9 (SIGKILL)"
    assert _exit_words(2) == "2"


def test_output_to_a_pipe_whose_reader_left_asks_to_stop_and_keeps_logging(tmp_path):
    read_end, write_end = os.pipe()
    stream = os.fdopen(write_end, "w")
    asked: list[str] = []
    output = Output(tmp_path / "up.log", stream=stream, on_closed=lambda: asked.append("stop"))
    output("first")
    assert os.read(read_end, 100) == b"first\n"
    assert output.check() and not asked
    os.close(read_end)
    assert not output.check() and asked == ["stop"]  # seen without writing
    output("second")  # goes to the file only, and raises nothing
    output.close()
    stream.close()
    logged = (tmp_path / "up.log").read_text().splitlines()
    assert [line.split(" ", 2)[2] for line in logged] == ["first", "second"]


def test_output_that_fails_to_write_asks_to_stop(tmp_path):
    read_end, write_end = os.pipe()
    stream = os.fdopen(write_end, "w")
    os.close(read_end)
    asked: list[str] = []
    output = Output(stream=stream, on_closed=lambda: asked.append("stop"))
    output("lost")
    assert output.closed and asked == ["stop"]
    stream.close()


def test_followed_logs_are_prefixed_by_the_process_name_and_bounded(tmp_path):
    planning, gateway = tmp_path / "planning.log", tmp_path / "gateway.log"
    planning.write_text("kernels ready\npart")
    gateway.write_text("g" * 5000 + "\n")
    shown: list[str] = []
    logs = {"planning": planning, "gateway": gateway}
    follower = LogFollower(lambda line, **_: shown.append(line), lambda: logs)
    follower.read()
    assert shown[0] == "planning   | kernels ready"
    assert shown[1].startswith("gateway    | ggg") and len(shown[1]) <= MAX_LOG_LINE_CHARS
    with planning.open("a") as log:
        log.write("ial line\n")
    follower.read()
    assert shown[2:] == ["planning   | partial line"]  # a line is shown once it is complete


def test_tail_shows_the_last_lines_bounded(tmp_path):
    log = tmp_path / "x.log"
    log.write_text("\n".join(f"line {i}" for i in range(30)) + "\n" + "h" * 10_000 + "\n")
    lines = tail(log, lines=3).splitlines()
    assert lines[:2] == ["    line 28", "    line 29"]
    assert len(lines[2]) <= MAX_LOG_LINE_CHARS and lines[2].endswith("characters cut]")
    assert tail(tmp_path / "missing.log") == "    (no log)"


def launch_flags(*argv: str):
    import argparse

    from services.system.cli import add_launch_arguments
    from services.system.defaults import DEFAULT_ENDPOINT
    from services.system.supervisor import router_endpoint

    parser = argparse.ArgumentParser()
    add_launch_arguments(parser)
    return router_endpoint(parser.parse_args(list(argv))), DEFAULT_ENDPOINT


def test_up_listens_with_l_and_joins_a_router_with_e_as_zenohs_flags_read():
    (default, start), endpoint = launch_flags()
    assert (default, start) == (endpoint, True)
    assert launch_flags("-l", "tcp/127.0.0.1:7500")[0] == ("tcp/127.0.0.1:7500", True)
    assert launch_flags("--connect", "tcp/127.0.0.1:7501")[0] == ("tcp/127.0.0.1:7501", False)


def test_listening_and_joining_at_once_is_refused(capsys):
    with pytest.raises(SystemExit) as stopped:
        launch_flags("-l", "tcp/127.0.0.1:7500", "-e", "tcp/127.0.0.1:7501")
    assert stopped.value.code == 2 and "not allowed with argument" in capsys.readouterr().err
