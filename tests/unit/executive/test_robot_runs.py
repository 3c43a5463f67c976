"""The robot runs in simulation: the shipped set is 5 scenes × (5 simple + 5 complex) judged commands, a
faulty file is named field by field, and one case driven is scored beside the oracle."""

from __future__ import annotations

import collections
import json

import pytest

from common.errors import UserError
from services.cli import main
from services.executive.robot_runs import ROBOT_RUNS, load_robot_runs, run_case
from services.planning.planner import Planner

pytestmark = pytest.mark.unit


def test_the_shipped_set_is_five_scenes_of_five_simple_and_five_complex_commands():
    cases = load_robot_runs()
    counts = collections.Counter((c.scene_name, c.kind) for c in cases)
    assert len({c.scene_name for c in cases}) == 5 and set(counts.values()) == {5} and len(cases) == 50
    assert len({c.id for c in cases}) == 50
    for case in cases:
        ids = {o.id for o in case.scene.objects}
        assert case.best <= case.valid <= ids, case.id


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda d: d.update(format="x"), "expected a JSON object with format"),
        (lambda d: d["cases"][0].update(scene="nowhere"), "cases[0]: scene 'nowhere'"),
        (lambda d: d["cases"][1].update(kind="odd"), "cases[1]: kind must be one of simple, complex"),
        (lambda d: d["cases"][2].update(text="fly to the moon"), "cases[2]: text:"),
        (lambda d: d["cases"][3].update(best=["zz"]), "cases[3]: best must be non-empty"),
        (lambda d: d["cases"][4].update(best=[]), "cases[4]: best must be non-empty"),
        (lambda d: d["scenes"]["yard"].update(bounds="wide"), "scenes.yard"),
        (lambda d: d.update(cases=[]), "no cases"),
    ],
)
def test_a_faulty_set_is_refused_naming_the_field(tmp_path, change, words):
    data = json.loads(ROBOT_RUNS.read_text())
    change(data)
    path = tmp_path / "runs.json"
    path.write_text(json.dumps(data))
    with pytest.raises(UserError, match=None) as error:
        load_robot_runs(path)
    assert words in str(error.value) and str(path) in str(error.value)


def test_one_case_driven_is_mapped_to_its_scene_object_and_set_beside_the_oracle():
    # The car in front of the building: in sight from the start.
    (case,) = [c for c in load_robot_runs() if c.id == "yard-s4"]
    result = run_case(case, Planner())
    assert result.goal == "c1" and result.best and result.valid and result.ended == "reached"
    assert result.oracle_goal == "c1" and result.oracle_m is not None and result.oracle_m > 0
    assert result.driven_m == pytest.approx(result.oracle_m, rel=0.5)


def test_evaluate_sensed_bad_input_is_one_line_and_status_2(capsys):
    assert main(["evaluate", "--sensed", "--only", "nothing-such"]) == 2
    assert "--only 'nothing-such'" in capsys.readouterr().err
    assert main(["evaluate", "--sensed", "--max-steps", "0", "--only", "yard-s4"]) == 2
    assert "expected 1 to 1000 legs" in capsys.readouterr().err
