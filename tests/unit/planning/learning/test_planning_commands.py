"""``tbsnav score-path``, ``demonstrate`` and ``train modes`` as a person runs them (in-process)."""

from __future__ import annotations

import io
import json
from unittest.mock import patch

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import REPO

from common.scene import default_scene, save_scene
from services.cli import main
from services.planning.learning.cli import DEMONSTRATIONS_FILE
from services.planning.learning.demonstrations import load_demonstrations

pytestmark = pytest.mark.unit


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_score_path_values(capsys):
    code, out, _ = run(capsys, "score-path", "--term", "quickly", "--path", "[[10, 0], [10, 2.5]]", "--json")
    assert code == 0
    straight = json.loads(out)
    assert set(straight) == {"term", "landmark", "cost", "optimal_cost", "ratio"}
    assert straight["term"] == "quickly" and straight["landmark"] is None
    # At least 1 per metre (the length's weight), and the straight line is optimal.
    assert straight["cost"] >= 2.5 and straight["cost"] == pytest.approx(straight["optimal_cost"], rel=1e-3)
    assert straight["ratio"] == pytest.approx(1.0, abs=1e-3)
    detour = "[[10, 0], [14, 1.0], [10, 2.5]]"
    code, out, _ = run(capsys, "score-path", "--term", "quickly", "--path", detour, "--json")
    assert json.loads(out)["ratio"] > 2.5
    code, out, _ = run(capsys, "score-path", "--term", "left", "--landmark", "5", "--path", detour)
    assert code == 0 and out.startswith("left (landmark 5): cost ")


def test_score_path_prefers_the_side_its_term_names(capsys):
    # Building 5 seen from (4.75, -1): west of it is its left.
    west = "[[4.75, -1], [1.5, 1], [1.5, 7], [4.75, 8]]"
    east = "[[4.75, -1], [8, 1], [8, 7], [4.75, 8]]"
    ratios = {}
    for term in ("left", "right"):
        for name, path in (("west", west), ("east", east)):
            _, out, _ = run(capsys, "score-path", "--term", term, "--landmark", "5", "--path", path, "--json")
            ratios[term, name] = json.loads(out)["ratio"]
    assert ratios["left", "west"] < ratios["left", "east"]
    assert ratios["right", "east"] < ratios["right", "west"]
    assert min(ratios.values()) >= 1.0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--term", "quickly", "--path", "[[10, 0], [10"], "--path: not valid JSON"),
        (["--term", "quickly", "--path", '{"x": 1}'], "--path: expected a list of at least two"),
        (["--term", "quickly", "--path", "[[10, 0], [10, 1, 2]]"], r"--path[1]: expected [x, y]"),
        (["--term", "slowly", "--path", "[[10, 0], [10, 2]]"], "unknown navigation term 'slowly'"),
        (["--term", "left", "--path", "[[10, 0], [10, 2]]"], "give --landmark ID"),
        (["--term", "left", "--landmark", "42", "--path", "[[10, 0], [10, 2]]"], "unknown landmark id '42'"),
        (["--term", "quickly", "--landmark", "5", "--path", "[[10, 0], [10, 2]]"], "takes no landmark"),
        (["--term", "quickly", "--path", "[[10, 0], [4, 4]]"], "enters obstacle 5 (Building)"),
        (["--term", "quickly", "--path", "[[10, 0], [90, 4]]"], "path point 1 (90.00, 4.00) lies outside"),
    ],
)
def test_score_path_errors(capsys, argv, message):
    code, out, err = run(capsys, "score-path", *argv)
    assert code == 2 and out == ""
    assert message in err and err.count("\n") == 1


@given(text=st.text(max_size=40))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_score_path_never_crashes_on_any_path_text(capsys, text):
    with patch("sys.stdin", io.StringIO("")):
        try:
            code, _, err = run(capsys, "score-path", "--term", "quickly", f"--path={text}")
        except SystemExit as error:  # argparse refusing the value
            code, err = error.code, capsys.readouterr().err
    assert code in (0, 2)
    assert "Traceback" not in err


def test_demonstrate_typed_headless_appends_and_draws(capsys, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    scene = tmp_path / "scene.json"
    save_scene(default_scene(), scene)
    out, png = tmp_path / "mine.json", tmp_path / "demo.png"
    monkeypatch.setattr("sys.stdin", io.StringIO("10 0\n8.5 5\n8.5 9\n\n"))
    common = ["demonstrate", "--scene", str(scene), "--term", "left", "--landmark", "14"]
    code, text, err = run(capsys, *common, "-o", str(out), "--png", str(png))
    assert code == 0, err
    assert "type waypoints" in err and "ratio" in text and f"kept as demonstration 0 of {out}" in text
    assert png.stat().st_size > 10_000
    typed = "[[10, 0], [13, 2], [13, 6]]"
    code, text, _ = run(capsys, *common, "-o", str(out), "--png", str(png), "--path", typed)
    assert code == 0 and "kept as demonstration 1" in text
    demos = load_demonstrations([out])
    assert [d.path[-1] for d in demos] == [(8.5, 9.0), (13.0, 6.0)]
    assert all(d.scene_ref == "scene.json" and d.landmark == "14" and d.source == "human" for d in demos)


def test_demonstrate_dry_run_keeps_nothing_and_refuses_bad_paths(capsys, tmp_path):
    out = tmp_path / "none.json"
    argv = ["demonstrate", "--term", "quickly", "-o", str(out), "--png", str(tmp_path / "d.png")]
    code, text, _ = run(capsys, *argv, "--dry-run", "--path", "[[10, 0], [10, 3]]")
    assert code == 0 and "ratio" in text and not out.exists()
    code, _, err = run(capsys, *argv, "--path", "[[10, 0]]")
    assert code == 2 and "at least two" in err and not out.exists()


def test_train_modes_check_reproduces_one_term(capsys):
    code, out, err = run(capsys, "train", "modes", "--terms", "quickly", "--check")
    assert code == 0, err
    assert "reproduced" in err and "iteration 150/150" in err
    assert out.startswith("| term |") and "| quickly | 10 / 5 |" in out


def test_demonstrate_keeps_paths_in_the_working_folder_by_default_never_in_the_package(
    capsys, tmp_path, monkeypatch
):
    package = REPO / "services" / "planning" / "learning" / "demos"
    before = {path: path.stat().st_mtime_ns for path in package.rglob("*")}
    monkeypatch.chdir(tmp_path)
    argv = ["demonstrate", "--term", "quickly", "--png", "d.png", "--path", "[[10, 0], [10, 3]]"]
    code, text, err = run(capsys, *argv)
    assert code == 0, err
    assert f"of {DEMONSTRATIONS_FILE}" in text and (tmp_path / DEMONSTRATIONS_FILE).is_file()
    assert {path: path.stat().st_mtime_ns for path in package.rglob("*")} == before
