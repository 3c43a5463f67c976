"""Learning w_R: the gradient, the L1 proximal step, determinism, the shipped weights reproduced (within
the weights' tolerance, the same answers)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from common.scene import default_scene
from common.tbs import parse
from common.tolerance import WEIGHTS_ABS, WEIGHTS_REL
from common.world import world_from_scene
from services.cli import main
from services.grounding.features import FEATURE_SETS
from services.grounding.inference import GroundingSettings, ground
from services.grounding.learning.cli import _differences as check_differences
from services.grounding.learning.dataset import DATA_FILE, load_examples
from services.grounding.learning.training import (
    TrainingSettings,
    _batch,
    _fista,
    _loss_and_gradient,
    _soft_threshold,
    evaluate,
    fit_relation,
)
from services.grounding.relations import (
    DEFAULT_FEATURE_SET,
    LEARNED_RELATIONS,
    RelationWeights,
    load_weights,
    shipped_weights,
    shipped_weights_path,
)
from services.pipeline.evaluate import evaluate_cases, load_judged_set

pytestmark = pytest.mark.unit

NO_PATH_COST = GroundingSettings(path_cost=False)


def _table_i() -> list[tuple[str, set[str], str]]:
    """The paper's Table I, as its own test module lists it (a folder up, so not on this one's path)."""
    spec = importlib.util.spec_from_file_location(
        "table_i_commands", Path(__file__).parents[1] / "test_grounding_table1.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.TABLE_I


TABLE_I = _table_i()


@pytest.fixture(scope="module")
def examples():
    """The shipped examples."""
    return load_examples(DATA_FILE)


@pytest.mark.parametrize("known_reference", [True, False], ids=["reference known", "reference marginalised"])
def test_the_gradient_matches_finite_differences(examples, known_reference: bool) -> None:
    """The analytic gradient of the mean negative log-likelihood equals central differences."""
    chosen = [e for e in examples if e.relation == "left" and e.split == "train"][:8]
    if not known_reference:
        chosen = [dataclasses.replace(e, reference=None) for e in chosen]
    batch, skipped = _batch(chosen, FEATURE_SETS["paper"], GroundingSettings())
    assert batch is not None and skipped == 0
    w = np.array([-0.2, 1.5, 0.3])
    _, gradient = _loss_and_gradient(batch, w)
    step = 1e-6
    numeric = [
        (_loss_and_gradient(batch, w + step * e)[0] - _loss_and_gradient(batch, w - step * e)[0]) / (2 * step)
        for e in np.eye(3)
    ]
    assert gradient == pytest.approx(numeric, rel=1e-5, abs=1e-7)


def test_the_proximal_step_and_a_lasso_by_hand() -> None:
    """Soft thresholding; min (w - 3)²/2 + λ|w| is w = 3 - λ, and 0 when λ > 3."""
    assert _soft_threshold(np.array([2.0, -0.5, 0.1]), 0.3).tolist() == pytest.approx([1.7, -0.2, 0.0])

    def objective(w):
        return float(0.5 * ((w - 3.0) ** 2).sum()), w - 3.0

    w, _, value = _fista(objective, 1, 0.5, TrainingSettings())
    assert w[0] == pytest.approx(2.5, abs=1e-5) and value == pytest.approx(0.125 + 1.25, abs=1e-6)
    w, _, _ = _fista(objective, 1, 4.0, TrainingSettings())
    assert w[0] == 0.0


def test_fitting_is_deterministic_and_l1_sparsifies(examples) -> None:
    """The same data twice gives the same weights bit for bit; a strong λ zeroes more of them."""
    chosen = [e for e in examples if e.relation == "near" and e.split == "train"]
    first, report = fit_relation("near", chosen, "extended")
    second, _ = fit_relation("near", chosen, "extended")
    assert first == second
    assert report.iterations < TrainingSettings().max_iterations
    sparse, _ = fit_relation("near", chosen, "extended", settings=TrainingSettings(l1=0.2))
    assert sum(v == 0 for v in sparse) > sum(v == 0 for v in first)


def test_learned_relations_beat_ignoring_them_on_held_out_examples(examples) -> None:
    """Against zero weights (labels alone), the shipped paper weights ground held-out goals far better."""
    from services.grounding.relations import shipped_weights

    held_out = [e for e in examples if e.split == "heldout"]
    paper = GroundingSettings(composition="paper")
    trained = evaluate(shipped_weights("paper"), held_out, paper)
    blind = evaluate(
        RelationWeights("paper", dict.fromkeys(LEARNED_RELATIONS, (0.0, 0.0, 0.0))), held_out, paper
    )
    for relation in LEARNED_RELATIONS:
        assert trained[relation].accuracy >= blind[relation].accuracy + 0.15, relation
        assert trained[relation].log_loss < blind[relation].log_loss, relation


def answers(weights: RelationWeights) -> dict[str, str | None]:
    """The goal grounded for every judged held-out case and every command of the paper's Table I."""
    cases = {o.case.id: o.goal for o in evaluate_cases(load_judged_set(), NO_PATH_COST, weights)}
    scene = default_scene()
    world = world_from_scene(scene)
    for text, _, _ in TABLE_I:
        result = ground(parse(text), world, scene.robot, settings=NO_PATH_COST, weights=weights)
        cases[text] = result.goal.id
    return cases


def moved_by_the_tolerance(weights: RelationWeights, seed: int) -> RelationWeights:
    """Every learned number moved by the whole tolerance, up or down at random: as far as another machine's
    training may land from the shipped file and still be called the same weights."""
    rng = np.random.default_rng(seed)

    def moved(values):
        values = np.asarray(values, dtype=float)
        step = np.maximum(np.abs(values) * WEIGHTS_REL, WEIGHTS_ABS)
        return tuple((values + rng.choice([-1.0, 1.0], size=values.shape) * step).tolist())

    return dataclasses.replace(
        weights,
        vectors={name: moved(v) for name, v in weights.vectors.items()},
        calibration=None
        if weights.calibration is None
        else {n: moved(v) for n, v in weights.calibration.items()},
        sharpness=None if weights.sharpness is None else moved([weights.sharpness])[0],
        acceptability=None
        if weights.acceptability is None
        else {n: moved(v) for n, v in weights.acceptability.items()},
    )


def test_training_reproduces_the_shipped_weights_within_the_tolerance(tmp_path, capsys) -> None:
    """`tbsnav train relations -o DIR` writes the shipped files up to the weights' tolerance (another
    CPU or BLAS differs in the last bits, never in an answer), and the retrained weights answer every
    judged case and Table I as the shipped ones do."""
    assert main(["train", "relations", "-o", str(tmp_path)]) == 0
    for feature_set in FEATURE_SETS:
        # The comparison `--check` makes, on the files this training wrote.
        trained = (tmp_path / shipped_weights_path(feature_set).name).read_text(encoding="utf-8")
        assert check_differences(shipped_weights_path(feature_set), trained) == [], feature_set
    out = capsys.readouterr().out
    assert "[paper] left:" in out and "iterations" in out  # progress
    assert "held-out" in out and "acc|ref" in out  # the table
    retrained = load_weights(tmp_path / shipped_weights_path(DEFAULT_FEATURE_SET).name)
    assert answers(retrained) == answers(shipped_weights())


def test_weights_moved_by_the_tolerance_give_every_answer_unchanged() -> None:
    """Why 1e-6 is the tolerance: weights that far from the shipped ones are the same model to every
    judged command and to Table I."""
    shipped = shipped_weights()
    expected = answers(shipped)
    assert len(expected) >= 70
    for seed in (1, 2):
        assert answers(moved_by_the_tolerance(shipped, seed)) == expected, seed


def test_check_compares_with_the_tolerance_and_names_a_weight_beyond_it(examples, tmp_path, capsys) -> None:
    """`--check` retrains and passes on the file it wrote; a number moved by 1e-8 of itself is the same
    weight, one moved by 1e-4 (of itself, or at least 1e-4) fails naming it. (On three examples per
    relation and split: the comparison, not the fit, is under test; the shipped files' reproduction is
    the test above.)"""
    lines = DATA_FILE.read_text(encoding="utf-8").splitlines()
    taken: dict[tuple[str, str], int] = {}
    small = []
    for line, example in zip(lines, examples, strict=True):
        key = (example.relation, example.split)
        if taken.get(key, 0) < 3:
            taken[key] = taken.get(key, 0) + 1
            small.append(line)
    data = tmp_path / "small.jsonl"
    data.write_text("\n".join(small) + "\n", encoding="utf-8")
    argv = ["train", "relations", "--feature-set", "paper", "--data", str(data), "-o", str(tmp_path)]
    assert main(argv) == 0
    assert main([*argv, "--check"]) == 0
    assert "reproduced (every number within 1e-06 relative" in capsys.readouterr().out
    written = tmp_path / "relations-paper.json"
    document = json.loads(written.read_text(encoding="utf-8"))
    document["relations"]["right"][1] *= 1 + 1e-8  # within the tolerance: the same weight
    written.write_text(json.dumps(document), encoding="utf-8")
    assert main([*argv, "--check"]) == 0
    document["relations"]["left"][0] += 1e-4 * max(1.0, abs(document["relations"]["left"][0]))
    written.write_text(json.dumps(document), encoding="utf-8")
    capsys.readouterr()
    assert main([*argv, "--check"]) == 1
    out = capsys.readouterr().out
    assert f"{written}: DIFFERS from the trained weights: relations.left[0]: " in out
    assert check_differences(tmp_path / "absent.json", "{}") == [f"no file at {tmp_path / 'absent.json'}"]
