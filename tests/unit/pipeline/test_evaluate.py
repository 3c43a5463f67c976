"""``tbsnav evaluate``: the judged held-out set, its scale invariance, its report, its errors."""

from __future__ import annotations

import json

import pytest

from services.cli import main
from services.grounding.inference import GroundingSettings
from services.grounding.relations import shipped_weights
from services.pipeline.evaluate import SCALES, TEST_SET, evaluate_cases, load_judged_set

pytestmark = pytest.mark.unit

OFF = GroundingSettings(path_cost=False)


def goals(scale: float) -> dict[str, str | None]:
    return {o.case.id: o.goal for o in evaluate_cases(load_judged_set(scale=scale), OFF, shipped_weights())}


def test_the_set_is_what_the_brief_asks() -> None:
    """At least 60 commands over at least 10 scenes at three scales, robots facing many ways."""
    cases = load_judged_set()
    assert len(cases) >= 60 and len({c.scene_name for c in cases}) >= 10
    assert {c.scale for c in cases} == set(SCALES)
    headings = {round(c.scene.robot.yaw, 2) for c in cases}
    assert len(headings) >= 8
    assert all(c.best <= c.acceptable and c.why for c in cases)


@pytest.mark.parametrize("factor", [0.05, 5.0])
def test_every_held_out_scene_scaled_grounds_the_same(factor: float) -> None:
    """The relative features have no metres in them: x0.05 and x5 give every answer unchanged."""
    assert goals(factor) == goals(1.0)


def test_the_frozen_test_set_is_apart_from_the_development_set() -> None:
    """Its own scenes (none shared with the development set), three scales, a why for every case."""
    test, development = load_judged_set(TEST_SET), load_judged_set()
    assert len(test) >= 40 and {c.scale for c in test} == set(SCALES)
    assert not {c.scene_name for c in test} & {c.scene_name for c in development}
    assert all(c.best <= c.acceptable and c.why for c in test)


def test_the_report_has_both_sets_relations_scales_and_the_papers_model(capsys) -> None:
    assert main(["evaluate", "--no-path-cost"]) == 0
    out = capsys.readouterr().out
    for row in ("left", "behind", "near", "away", "between", "composite", "unknown name", *SCALES, "all"):
        assert any(line.startswith(row) for line in out.splitlines()), row
    assert "Table II" in out and "80 %" in out and "Table III" in out
    assert "single-best cases right:" in out
    assert out.count("judged commands over") == 2
    summary = out[out.index("summary") :].splitlines()[1:]
    assert [line.split()[:2] for line in summary] == [
        ["development", "model"],
        ["development", "paper"],
        ["test", "model"],
        ["test", "paper"],
    ]


def test_json_and_the_papers_composition(capsys) -> None:
    assert main(["evaluate", "--no-path-cost", "--composition", "paper", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    cases = document["development"]["cases"]
    assert len(cases) == len(load_judged_set()) and {"goal", "best", "acceptable"} <= set(cases[0])
    assert len(document["test"]["paper_model_cases"]) == len(load_judged_set(TEST_SET))


def test_a_refused_command_is_a_miss_with_its_error(tmp_path, capsys) -> None:
    """A frozen set is not edited to fit the parser: what the language refuses counts as a miss."""
    data = json.loads(TEST_SET.read_text())
    data["cases"] = [dict(data["cases"][0], text="hover over the car")]
    path = tmp_path / "set.json"
    path.write_text(json.dumps(data))
    assert main(["evaluate", "--set", str(path), "--no-path-cost", "--json"]) == 0
    [case] = json.loads(capsys.readouterr().out)["cases"]
    assert case["category"] == "refused" and not case["best"] and case["error"].startswith("refused:")


def test_a_bad_set_file_is_named(tmp_path, capsys) -> None:
    bad = tmp_path / "set.json"
    bad.write_text(
        json.dumps({"format": "tbsnav.judged-set/1", "scenes": {}, "cases": [{"scene": "nowhere"}]})
    )
    assert main(["evaluate", "--set", str(bad)]) == 2
    assert "cases[0]" in capsys.readouterr().err
    assert main(["evaluate", "--scale", "-1"]) == 2
