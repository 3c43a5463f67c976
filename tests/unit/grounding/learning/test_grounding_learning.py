"""Learning w_R: the gradient, the L1 proximal step, determinism, the shipped weights reproduced exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from services.cli import main
from services.grounding.features import FEATURE_SETS
from services.grounding.inference import GroundingSettings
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
from services.grounding.relations import LEARNED_RELATIONS, RelationWeights, shipped_weights_path

pytestmark = pytest.mark.unit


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


def test_training_reproduces_the_shipped_weights_exactly(tmp_path, capsys) -> None:
    """`tbsnav train relations -o DIR` writes byte-for-byte the shipped files; --check agrees."""
    assert main(["train", "relations", "-o", str(tmp_path)]) == 0
    for feature_set in FEATURE_SETS:
        shipped = shipped_weights_path(feature_set)
        assert (tmp_path / shipped.name).read_bytes() == shipped.read_bytes(), feature_set
    out = capsys.readouterr().out
    assert "[paper] left:" in out and "iterations" in out  # progress
    assert "held-out" in out and "acc|ref" in out  # the table
    assert main(["train", "relations", "--check"]) == 0
    assert "reproduced exactly" in capsys.readouterr().out
