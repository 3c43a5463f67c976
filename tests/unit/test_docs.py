"""The documentation holds: cited docs/ paths exist, links resolve, example scenes load, no contract cited."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from functools import cache
from pathlib import Path

import pytest
from support import CONTRACT_WORDS, REPO

from common.scene import SCENE_FORMAT, parse_scene
from common.world import world_from_scene
from services.pipeline.chain import ground_text

pytestmark = pytest.mark.unit

PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
"""The user-facing pages: the front page and every page of docs/."""

CITING = ("common", "services", "schemas", "bench", "tests", "deploy", "docs")
"""Folders whose files may cite a docs/ path (with the README, the Makefile and pyproject.toml)."""

TEXT_SUFFIXES = {".py", ".md", ".lark", ".toml", ".json5", ".txt", ".json", ".jsonl"}

DOCS_PATH = re.compile(r"(?<![\w./-])docs/[\w./-]*[\w/]")
FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.M | re.S)
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^(#{1,6})[ \t]+(.+?)[ \t]*#*[ \t]*$", re.M)
JSON_BLOCK = re.compile(r"^```json[ \t]*\n(.*?)^```", re.M | re.S)


def citing_files() -> list[Path]:
    files = [REPO / "README.md", REPO / "Makefile", REPO / "pyproject.toml"]
    for folder in CITING:
        files += [p for p in (REPO / folder).rglob("*") if p.is_file() and p.suffix in TEXT_SUFFIXES]
    return [p for p in files if "__pycache__" not in p.parts and p != Path(__file__).resolve()]


def without_code_blocks(text: str) -> str:
    return FENCE.sub("", text)


def slug(heading: str) -> str:
    """The anchor GitHub gives a heading: its text, lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link in a heading reads as its text
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


@cache
def anchors(page: Path) -> frozenset[str]:
    seen: dict[str, int] = {}
    found = set()
    for match in HEADING.finditer(without_code_blocks(page.read_text(encoding="utf-8"))):
        base = slug(match.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f"{base}-{count}")
    return frozenset(found)


def test_the_pages_are_found():
    names = {page.name for page in PAGES}
    assert {"README.md", "tbs.md", "grounding.md", "planning.md", "perception.md"} <= names
    assert anchors(REPO / "docs" / "perception.md") >= {"the-scene-file-tbsnavscene1", "limits"}


def test_every_docs_path_cited_anywhere_exists():
    cited: dict[str, list[str]] = {}
    for path in citing_files():
        for match in DOCS_PATH.finditer(path.read_text(encoding="utf-8", errors="replace")):
            cited.setdefault(match.group(0).rstrip("."), []).append(str(path.relative_to(REPO)))
    assert "docs/tbs.md" in cited and "docs/img/plan_covertly.png" in cited, sorted(cited)
    missing = {target: sources for target, sources in cited.items() if not (REPO / target).exists()}
    listing = "\n".join(f"{target} (in {', '.join(sources)})" for target, sources in missing.items())
    assert missing == {}, f"cited but missing:\n{listing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO)))
def test_every_relative_link_resolves(page: Path):
    broken = []
    for match in LINK.finditer(without_code_blocks(page.read_text(encoding="utf-8"))):
        target = match.group(1)
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto: ...
            continue
        path_part, _, anchor = target.partition("#")
        resolved = (page.parent / path_part).resolve() if path_part else page
        if not resolved.exists():
            broken.append(f"{target}: no such file")
        elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
            broken.append(f"{target}: no heading with the anchor #{anchor}")
    assert broken == [], f"{page.name}:\n" + "\n".join(broken)


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO)))
def test_no_page_cites_the_design_page_or_a_contract_number(page: Path):
    for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
        found = CONTRACT_WORDS.search(line)
        assert found is None, f"{page.name}:{number} cites {found[0]}: {line.strip()}"


def example_scenes() -> list[tuple[str, str]]:
    return [
        (f"{page.name}#{k}", block)
        for page in PAGES
        for k, block in enumerate(JSON_BLOCK.findall(page.read_text(encoding="utf-8")))
        if SCENE_FORMAT in block
    ]


@pytest.mark.parametrize(("where", "block"), example_scenes(), ids=[where for where, _ in example_scenes()])
def test_every_example_scene_loads(where: str, block: str):
    scene = parse_scene(json.loads(block))
    assert scene.objects and not scene.warnings, where


def test_the_front_page_example_scene_answers_as_the_front_page_says():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    (block,) = [b for b in JSON_BLOCK.findall(text) if SCENE_FORMAT in b]
    scene = parse_scene(json.loads(block))
    world = world_from_scene(scene)
    assert {o.id: dict(o.labels) for o in scene.objects}["van"] == {"Car": 0.7, "Wall": 0.3}
    for command, goal in [
        ("navigate to the car behind the grass", "red-car"),
        ("navigate to the car right of the grass", "van"),
    ]:
        said = " ".join(text.split())  # the claim may wrap across lines
        assert command.removeprefix("navigate to ") in said and f"`{goal}`" in said, command
        assert ground_text(command, world, scene.robot).goal.id == goal, command


def test_a_broken_link_or_path_is_caught(tmp_path: Path):
    """The checks above find what they look for: a missing page, a wrong anchor, a contract number."""
    page = tmp_path / "page.md"
    page.write_text("# Top\n\n[a](missing.md) [b](#top) [c](#nowhere)\n\n```\n[d](inside-code.md)\n```\n")
    links = [m.group(1) for m in LINK.finditer(without_code_blocks(page.read_text()))]
    assert links == ["missing.md", "#top", "#nowhere"]
    assert anchors(page) == {"top"}
    assert slug("The scene file (`tbsnav.scene/1`)") == "the-scene-file-tbsnavscene1"
    assert DOCS_PATH.findall("see docs/tbs.md. and docs/img/x.png)") == ["docs/tbs.md", "docs/img/x.png"]
    assert CONTRACT_WORDS.search("the JSON of C3") and CONTRACT_WORDS.search("see DESIGN.md")
    assert not CONTRACT_WORDS.search("C++ and 3C and C10")


def test_no_file_cites_a_page_that_is_not_in_the_repository():
    """Docstrings, comments and pages cite the project's own docs: the design page lives elsewhere."""
    citing = [
        f"{path.relative_to(REPO)}:{number}"
        for path in citing_files()
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
        if "DESIGN.md" in line
    ]
    assert citing == [], citing


def test_the_layout_page_names_every_module():
    text = (REPO / "docs" / "layout.md").read_text(encoding="utf-8")
    named = set(re.findall(r"[\w]+", text))
    modules = [
        path
        for folder in ("common", "services", "schemas")
        for path in (REPO / folder).rglob("*.py")
        if path.stem not in {"__init__", "__main__"} and "__pycache__" not in path.parts
    ]
    assert len(modules) > 100
    missing = sorted(str(p.relative_to(REPO)) for p in modules if p.stem not in named)
    assert missing == [], missing


def test_the_front_page_says_what_make_test_installs_and_what_happens_without_root():
    tools = re.search(r"^SYSTEM_TOOLS := (.*)$", (REPO / "Makefile").read_text(encoding="utf-8"), re.M)
    assert tools is not None
    packages = [pair.partition(":")[2] for pair in tools.group(1).split()]
    said = " ".join((REPO / "README.md").read_text(encoding="utf-8").split())
    assert "Both need only Python" not in said
    head = said[said.index("## Two commands") : said.index("## A five-minute tour")]
    assert all(package.lower() in head.lower() for package in packages), packages
    assert "apt-get" in head and "root" in head and "sudo" in head


def test_without_root_make_names_the_missing_packages_and_installs_nothing(tmp_path):
    runuser = shutil.which("runuser")
    if os.geteuid() != 0 or runuser is None:
        pytest.skip("needs root, to run make as another user")
    command = [runuser, "-u", "nobody", "--", "make", "-s", "-C", str(REPO), "system-tools"]
    missing = "SYSTEM_TOOLS=tbsnav-no-such-tool:tbsnav-no-such-package"
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    result = subprocess.run(
        [*command, missing], capture_output=True, text=True, timeout=60, check=False, env=env
    )
    assert result.returncode != 0
    assert "the tests need tbsnav-no-such-package" in result.stderr
    assert "apt-get install -y tbsnav-no-such-package" in result.stderr and "E:" not in result.stderr
