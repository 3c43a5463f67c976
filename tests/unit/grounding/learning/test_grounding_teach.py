"""``tbsnav teach``: the picture, the listing, and examples kept from flags or from a prompt loop."""

from __future__ import annotations

import pytest

from common.scene import default_scene
from services.cli import main
from services.grounding.learning.dataset import load_examples
from services.grounding.learning.teach import TeachSession, render_scene, scene_listing

pytestmark = pytest.mark.unit


def test_the_picture_is_a_png(tmp_path) -> None:
    """A PNG file with content comes out, highlighted objects or not."""
    path = render_scene(default_scene(), tmp_path / "scene.png", highlight=["17"])
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_the_listing_numbers_every_object_as_the_robot_sees_it() -> None:
    """One line per object with its likeliest label; the hydrant is 'unknown'; bearings from the heading."""
    text = scene_listing(default_scene())
    lines = text.splitlines()
    assert len(lines) == 2 + 18
    hydrant = next(line for line in lines if line.split()[0] == "12")
    assert "unknown" in hydrant
    grass = next(line for line in lines if line.split()[0] == "13")
    assert grass.split()[-1] in {"+0", "-0"}  # straight ahead of the robot facing north


def test_a_session_keeps_valid_examples_and_refuses_bad_ones(tmp_path) -> None:
    """add() appends at once; a bad id is refused with the reason and nothing is written."""
    out = tmp_path / "mine.jsonl"
    session = TeachSession(default_scene(), out)
    assert session.add("navigate to the car left of the grass", "17", "13") == 1
    with pytest.raises(ValueError, match="'99' is not an object id"):
        session.add("navigate to the car left of the grass", "99")
    (example,) = load_examples(out)
    assert (example.answer, example.reference, example.relation) == ("17", "13", "left")


def test_the_prompt_loop(tmp_path) -> None:
    """Scripted answers: one good example, one refused, then an empty command ends the loop."""
    replies = iter(["navigate to car right of grass", "18", "", "navigate to car behind grass", "7x", "", ""])
    said: list[str] = []
    session = TeachSession(default_scene(), tmp_path / "loop.jsonl", split="heldout")
    assert session.interact(lambda prompt: next(replies), said.append) == 1
    assert any(line.startswith("not kept:") and "'7x'" in line for line in said)
    (example,) = load_examples(tmp_path / "loop.jsonl")
    assert example.split == "heldout" and example.reference is None


def test_end_of_input_ends_the_loop(tmp_path) -> None:
    """Ctrl-D at a prompt stops cleanly."""

    def closed(prompt: str) -> str:
        raise EOFError

    assert TeachSession(default_scene(), tmp_path / "x.jsonl").interact(closed, lambda line: None) == 0


def test_teach_from_flags(tmp_path, capsys) -> None:
    """`tbsnav teach --command --answer` appends one example; half the pair, or no target, is a user error."""
    out = tmp_path / "t.jsonl"
    png = tmp_path / "s.png"
    args = ["teach", "-o", str(out), "--png", str(png), "--command", "navigate to car front of grass"]
    assert main([*args, "--answer", "14"]) == 0
    assert png.is_file() and len(load_examples(out)) == 1
    assert main(args) == 2
    assert "--command and --answer go together" in capsys.readouterr().err
    assert main(["teach", "--command", "navigate to car front of grass", "--answer", "14"]) == 2
    assert "-o FILE or --profile NAME" in capsys.readouterr().err


def test_teach_list_shows_the_objects_without_a_data_set(capsys) -> None:
    """``tbsnav teach --list`` only looks: it needs no -o or --profile, as docs/grounding.md shows it."""
    assert main(["teach", "--list"]) == 0
    listing = capsys.readouterr().out
    assert listing == scene_listing(default_scene()) + "\n" and "18" in listing
