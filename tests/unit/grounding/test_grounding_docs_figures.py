"""The figures docs/grounding.md and docs/meaning.md quote are the code's own."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from services.grounding.between import MAX_PAIRS, TEMPLATE
from services.grounding.inference import GroundingSettings
from services.grounding.proximity import SAME_SIDE_DEG

pytestmark = pytest.mark.unit

DOCS = Path(__file__).parents[3] / "docs"
GROUNDING = (DOCS / "grounding.md").read_text(encoding="utf-8")
MEANING = (DOCS / "meaning.md").read_text(encoding="utf-8")
DEFAULTS = GroundingSettings()


def settings_table() -> dict[str, str]:
    """The settings table of docs/grounding.md: each backticked setting name → its default column."""
    rows = {}
    for line in GROUNDING.splitlines():
        match = re.match(r"\| `(\w+)`(?:, `(\w+)`)?(?: \(`[^)]*`\))? \| ([^|]+) \|", line)
        if match:
            first, second, value = match.groups()
            values = [v.strip() for v in value.split(",")]
            rows[first] = values[0]
            if second:
                rows[second] = values[1]
    return rows


def test_the_settings_table_gives_the_codes_defaults() -> None:
    table = settings_table()
    for name in (
        "epsilon",
        "building_threshold",
        "alpha",
        "reference_mass",
        "candidate_mass",
        "max_goals",
        "max_landmarks",
        "confident_above",
        "joint_top",
        "explanation_top",
    ):
        assert float(table[name]) == pytest.approx(float(getattr(DEFAULTS, name))), name
    assert table["node_scale"] == f"`{DEFAULTS.node_scale}`"
    assert table["composition"] == f"`{DEFAULTS.composition}`"


def test_every_alpha_quoted_is_the_default_and_the_scaling_is_min_max() -> None:
    quoted = {float(value) for value in re.findall(r"α = (\d+(?:\.\d+)?)", GROUNDING + MEANING)}
    assert quoted == {DEFAULTS.alpha}
    assert "c_max − c_min" in GROUNDING and "c̄" not in GROUNDING


def test_the_between_template_and_limits_are_the_codes() -> None:
    pairs = re.findall(r"(\d+(?:\.\d+)?)°\s+→\s+(\d+(?:\.\d+)?)", MEANING[MEANING.index("## Between") :])
    assert tuple(float(d) for d, _ in pairs) == TEMPLATE[0]
    assert tuple(float(r) for _, r in pairs) == TEMPLATE[1]
    assert f"at most {MAX_PAIRS}" in MEANING
    assert f"within {SAME_SIDE_DEG:g}°" in MEANING
