"""``tbsnav recording info|repair|export`` and ``tbsnav replay``, as a person meets them (in-process)."""

from __future__ import annotations

import io
import json
import re
from datetime import UTC, datetime

import pytest
from mcap.reader import make_reader
from recording_support import system_samples
from support import REPO

from services.cli import main
from services.recorder.reading import info
from services.recorder.replay import retarget
from services.recorder.writer import Recording, output_path, rotated_path

pytestmark = pytest.mark.unit

RECORDING = REPO / "recordings" / "default-scene.mcap"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def cut_recording(tmp_path):
    """A recording cut in its last chunk, as a killed recorder leaves it."""
    whole = tmp_path / "whole.mcap"
    recording = Recording(whole, chunk_bytes=600)
    recording.write_all(system_samples())
    recording.finish()
    data = whole.read_bytes()
    summary = make_reader(io.BytesIO(data)).get_summary()
    last = max(summary.chunk_indexes, key=lambda index: index.chunk_start_offset)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])
    return cut


def test_info_describes_a_committed_recording(capsys):
    code, out, err = run(capsys, "recording", "info", str(RECORDING))
    assert code == 0, err
    assert "profile:     tbsnav" in out and "tbsnav.GatewayRequest/1" in out
    assert "tbsnav/robot1/gateway/reply" in out and "tbsnav/robot1/plan" in out
    assert "DAMAGED" not in out and "dropped=0" in out


@pytest.mark.parametrize("command", [["recording", "info"], ["replay"], ["recording", "export"]])
def test_a_missing_file_or_one_that_is_not_mcap_is_one_line_and_exit_2(capsys, tmp_path, command):
    out = ["-o", str(tmp_path / "out.mcap")] if command[-1] == "export" else []
    code, _, err = run(capsys, *command, str(tmp_path / "nope.mcap"), *out)
    assert code == 2 and "no recording" in err and "nope.mcap" in err and "Traceback" not in err
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording")
    code, _, err = run(capsys, *command, str(text), *out)
    assert code == 2 and "not an MCAP file" in err and err.count("\n") == 1


@pytest.mark.parametrize("command", [["replay"], ["recording", "export"]])
def test_a_bad_key_expression_is_one_line_and_exit_2(capsys, tmp_path, command):
    out = ["-o", str(tmp_path / "out.mcap")] if command[-1] == "export" else []
    code, _, err = run(capsys, *command, str(RECORDING), *out, "--keys", "tbsnav/robot*/world")
    assert code == 2 and "uses * inside a chunk" in err


def test_replay_refuses_a_rate_that_is_not_positive(capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["replay", str(RECORDING), "--rate", "0"])
    assert stopped.value.code == 2 and "expected a positive number" in capsys.readouterr().err


def test_repair_writes_a_whole_copy_beside_the_file_and_never_over_one(capsys, tmp_path):
    cut = cut_recording(tmp_path)
    assert info(cut).damage
    code, out, err = run(capsys, "recording", "repair", str(cut))
    repaired = tmp_path / "cut.repaired.mcap"
    assert code == 0, err
    assert "kept the first" in out and "bytes lost" not in out and str(repaired) in out
    assert make_reader(repaired.open("rb")).get_summary() is not None and not info(repaired).damage
    code, _, err = run(capsys, "recording", "repair", str(cut))
    assert code == 2 and "exists" in err and "--force" in err
    assert run(capsys, "recording", "repair", str(cut), "--force")[0] == 0


def test_repair_in_place_replaces_the_damaged_file(capsys, tmp_path):
    cut = cut_recording(tmp_path)
    kept = len(list(make_reader(io.BytesIO((tmp_path / "whole.mcap").read_bytes())).iter_messages()))
    code, out, err = run(capsys, "recording", "repair", str(cut), "--in-place")
    assert code == 0, err
    assert f"written whole with summary and index to {cut}" in out
    summary = make_reader(cut.open("rb")).get_summary()
    assert summary is not None and 0 < summary.statistics.message_count < kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap", "whole.mcap"]
    code, _, err = run(capsys, "recording", "repair", str(cut), "--in-place", "-o", str(tmp_path / "x.mcap"))
    assert code == 2 and "not both" in err


def test_export_writes_foxglove_messages_and_says_what_it_left_out(capsys, tmp_path):
    out_path = tmp_path / "foxglove.mcap"
    code, out, err = run(capsys, "recording", "export", str(RECORDING), "-o", str(out_path))
    assert code == 0, err
    assert "/tbsnav/robot1/world" in out and "/tbsnav/robot1/plan" in out and "left out:" in out
    assert "attachment tbsnav-foxglove-layout.json" in out and "--layout FILE" in out
    assert make_reader(out_path.open("rb")).get_summary().statistics.message_count > 0
    code, _, err = run(capsys, "recording", "export", str(RECORDING), "-o", str(out_path))
    assert code == 2 and "exists" in err


def test_export_writes_beside_the_recording_by_default_and_the_layout_as_a_file_to_import(capsys, tmp_path):
    source = tmp_path / "run.mcap"
    source.write_bytes(RECORDING.read_bytes())
    layout = tmp_path / "run.layout.json"
    code, out, err = run(capsys, "recording", "export", str(source), "--layout", str(layout))
    assert code == 0, err
    exported = tmp_path / "run.foxglove.mcap"
    assert make_reader(exported.open("rb")).get_summary().statistics.message_count > 0
    attached = {a.name: a.data for a in make_reader(exported.open("rb")).iter_attachments()}
    assert attached["tbsnav-foxglove-layout.json"].decode() == layout.read_text()
    assert json.loads(layout.read_text()) and "Import from file" in out


def test_info_on_a_cut_file_exits_1_so_a_script_can_tell(capsys, tmp_path):
    cut = cut_recording(tmp_path)
    code, out, _ = run(capsys, "recording", "info", str(cut))
    assert code == 1 and "DAMAGED" in out
    code, out, _ = run(capsys, "recording", "info", str(cut), "--json")
    assert code == 1 and json.loads(out)["damage"]
    assert run(capsys, "recording", "info", str(tmp_path / "whole.mcap"))[0] == 0


def test_info_prints_the_start_as_a_date_and_time_and_the_epoch_in_json(capsys):
    out = run(capsys, "recording", "info", str(RECORDING))[1]
    document = json.loads(run(capsys, "recording", "info", str(RECORDING), "--json")[1])
    start = datetime.fromtimestamp(document["start_ns"] / 1e9, tz=UTC)
    (line,) = [line for line in out.splitlines() if line.startswith("start:")]
    assert line.split(maxsplit=1)[1].startswith(start.strftime("%Y-%m-%d %H:%M:%S")) and line.endswith("UTC")
    assert document["start"] == line.split(maxsplit=1)[1] and isinstance(document["start_ns"], int)


def test_info_says_over_what_span_a_channel_rate_is(capsys):
    out = run(capsys, "recording", "info", str(RECORDING))[1]
    rated = [line for line in out.splitlines() if " Hz)" in line]
    assert rated and all(re.search(r"msgs over \d+\.\d{3} s \(\d+\.\d{2} Hz\)", line) for line in rated)


def test_replay_moves_keys_to_another_robot_and_leaves_other_keys():
    assert retarget("tbsnav/robot1/world", "e2e1") == "tbsnav/e2e1/world"
    assert retarget("tbsnav/robot1/alive/planning", "x") == "tbsnav/x/alive/planning"
    assert retarget("tbsnav/robot1", "x") == "tbsnav/x"
    assert retarget("other/robot1/world", "x") == "other/robot1/world"
    assert retarget("tbsnav", "x") == "tbsnav"


def test_a_new_recording_in_a_folder_is_named_by_its_start_and_never_takes_a_used_name(tmp_path):
    started = datetime(2025, 3, 1, 14, 25, 3)
    first = output_path(tmp_path, started)
    assert first == tmp_path / "tbsnav-20250301-142503.mcap"
    first.write_bytes(b"")
    second = output_path(tmp_path, started)
    assert second == tmp_path / "tbsnav-20250301-142503-2.mcap"
    rotated_path(second, 0).write_bytes(b"")  # a split recording of that name
    assert output_path(tmp_path, started) == tmp_path / "tbsnav-20250301-142503-3.mcap"
    assert output_path(tmp_path / "mine.mcap") == tmp_path / "mine.mcap"
    with pytest.raises(FileExistsError, match="never overwrites"):
        output_path(first)
    with pytest.raises(FileNotFoundError, match="no folder"):
        output_path(tmp_path / "missing" / "x.mcap")
