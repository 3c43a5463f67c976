"""The rules of the house, read from the code's own imports: which module may import which.

- Cores import no Zenoh and not the bus: every module of ``common/`` but ``common/bus/``,
  and of every service but its shells (``service.py``; the chat client's ``chat.py`` and ``cli.py``).
- No service imports another service's package; only ``services/pipeline`` (the offline chain) and
  ``services/executive`` (searches with the robot in the loop) join grounding and planning, and
  ``services/system`` uses the gateway's chat client and pictures.
- The operator's views (``services/views``) are clients: they import no service's package, and their
  state and page server know neither Zenoh nor the bus (only the link, the bridge and the command do).
- ``common/`` and ``schemas/`` import nothing from ``services/``; ``schemas/`` nothing of ``common/``.
- A service's run-time modules do not import its learning; the scripted teacher and demonstrator,
  which wrote the shipped data, are imported by nothing outside themselves.
- The offline commands, run in-process, load neither Zenoh nor the bus.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from functools import cache
from pathlib import Path

import pytest
from support import REPO

pytestmark = pytest.mark.unit

SERVICES = ("perception", "grounding", "planning", "gateway", "recorder")
"""The services of deploy/system.toml: each a package of services/ that no other service imports."""

SHELLS = {
    "services/gateway/chat.py",
    "services/gateway/cli.py",
    "services/recorder/cli.py",
    "services/views/link.py",
    "services/views/foxglove_bridge.py",
    "services/views/cli.py",
}
"""Modules besides each ``service.py`` that wire a core to the bus: the chat client and its command,
the recorder's commands (replay publishes), and the views' link to the bus, the Foxglove bridge and
their commands."""

SYSTEM_MAY_USE = {"services.gateway.chat", "services.gateway.pictures"}
"""What the system-level programs (the demo) use of a service: the chat client and its pictures."""

ISOLATED = ("services.grounding.learning.teacher", "services.planning.learning.demonstrator")
"""The scripted makers of the shipped data: their rules must not leak into the models."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def imports() -> dict[str, set[str]]:
    """Every module of common/, schemas/ and services/ and the modules its import statements name.

    All of them: at the top, inside functions, and under ``TYPE_CHECKING``.
    ``from package import name`` counts as importing both the package and
    ``package.name``, which may be a module.
    """
    found: dict[str, set[str]] = {}
    for root in ("common", "schemas", "services"):
        for path in sorted((REPO / root).rglob("*.py")):
            names: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    names.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom):
                    assert node.level == 0, f"{path}: relative import"
                    module = node.module or ""
                    names.add(module)
                    names.update(f"{module}.{alias.name}" for alias in node.names)
            found[module_name(path)] = names
    return found


def path_of(module: str) -> str:
    path = module.replace(".", "/")
    return f"{path}.py" if (REPO / f"{path}.py").is_file() else f"{path}/__init__.py"


def within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def offenders(modules: list[str], forbidden: object) -> list[str]:
    """``module -> name`` for each import of ``modules`` that ``forbidden(module, name)`` refuses."""
    return sorted(
        f"{module} -> {name}"
        for module in modules
        for name in imports()[module]
        if forbidden(module, name)  # type: ignore[operator]
    )


def test_the_tree_is_read():
    modules = imports()
    assert len(modules) > 90
    assert {"common.bus.service", "services.pipeline.chain", "services.planning.planner"} <= set(modules)


def is_core(module: str) -> bool:
    path = path_of(module)
    if within(module, "common"):
        return not within(module, "common.bus")
    if within(module, "services.system") or module in ("services", "services.cli"):
        return False
    return not (path.endswith("/service.py") or path in SHELLS)


def test_cores_import_no_zenoh_and_not_the_bus():
    cores = [m for m in imports() if is_core(m)]
    assert "common.world" in cores and "services.grounding.inference" in cores
    assert "services.planning.service" not in cores
    bad = offenders(cores, lambda _m, name: within(name, "zenoh") or within(name, "common.bus"))
    assert bad == [], "a core imports Zenoh or the bus:\n" + "\n".join(bad)


def service_of(name: str) -> str | None:
    for service in SERVICES:
        if within(name, f"services.{service}"):
            return service
    return None


def test_no_service_imports_another_service():
    def crosses(module: str, name: str) -> bool:
        mine, theirs = service_of(module), service_of(name)
        return mine is not None and theirs is not None and mine != theirs

    bad = offenders(list(imports()), crosses)
    assert bad == [], "a service imports another one:\n" + "\n".join(bad)


def _views_outside_the_people_pages() -> list[str]:
    return [m for m in imports() if within(m, "services.views") and not within(m, "services.views.people")]


def test_the_views_import_no_service_and_their_state_and_page_server_no_bus():
    """The live views are clients of the bus only; the people pages (their own test below) use grounding's
    learning, and only `tbsnav console` reaches them."""
    views = _views_outside_the_people_pages()
    assert {"services.views.state", "services.views.console", "services.views.link"} <= set(views)
    assert offenders(views, lambda _m, name: service_of(name) is not None) == []
    assert is_core("services.views.state") and is_core("services.views.console")
    # The recording export and the live bridge draw with one module of common/, which knows no bus.
    both = ("services.recorder.export", "services.views.foxglove_bridge")
    assert all("common.foxglove" in imports()[module] for module in both)


def test_the_people_pages_are_cores_that_only_the_console_command_mounts():
    """The teach and study pages (services/views/people) use grounding's learning like an offline command;
    they know neither Zenoh nor the bus, and the views reach them only from `tbsnav console`, which mounts
    them."""
    people = [m for m in imports() if within(m, "services.views.people")]
    assert {"services.views.people.teach", "services.views.people.study", "services.views.people.web"} <= set(
        people
    )
    assert all(is_core(m) for m in people)
    assert offenders(people, lambda _m, name: within(name, "zenoh") or within(name, "common.bus")) == []
    views = _views_outside_the_people_pages()
    mounting = {m for m in views if any(within(name, "services.views.people") for name in imports()[m])}
    assert mounting == {"services.views.cli"}


def test_only_the_pipeline_and_the_executive_join_grounding_and_planning():
    def joins(module: str) -> bool:
        reached = {service_of(name) for name in imports()[module]}
        return {"grounding", "planning"} <= reached

    joining = sorted(m for m in imports() if joins(m))
    assert any(within(m, "services.pipeline") for m in joining), joining
    assert any(within(m, "services.executive") for m in joining), joining
    assert all(within(m, "services.pipeline") or within(m, "services.executive") for m in joining), joining


def test_the_system_programs_use_only_the_chat_client_of_the_services():
    programs = [m for m in imports() if within(m, "services.system")]
    assert "services.system.demo" in programs

    def beyond(_module: str, name: str) -> bool:
        return (
            service_of(name) is not None
            and name not in SYSTEM_MAY_USE
            and not any(within(name, allowed) for allowed in SYSTEM_MAY_USE)
        )

    assert offenders(programs, beyond) == []


def test_common_and_schemas_import_nothing_of_services():
    lower = [m for m in imports() if within(m, "common") or within(m, "schemas")]
    assert offenders(lower, lambda _m, name: within(name, "services")) == []


def test_schemas_is_the_ground_floor():
    """The wire contract stands alone: the records generate it from above (common.schema_files)."""
    wire = [m for m in imports() if within(m, "schemas")]
    assert wire and offenders(wire, lambda _m, name: within(name, "common") or within(name, "services")) == []


def test_run_time_modules_do_not_import_their_learning():
    def learns(module: str, name: str) -> bool:
        service = service_of(module)
        if service not in ("grounding", "planning") or within(module, f"services.{service}.learning"):
            return False
        return within(name, f"services.{service}.learning")

    assert offenders(list(imports()), learns) == []


def test_the_scripted_teacher_and_demonstrator_stay_out_of_everything_else():
    def leaks(module: str, name: str) -> bool:
        return any(within(name, maker) and not within(module, maker) for maker in ISOLATED)

    assert offenders(list(imports()), leaks) == []


OFFLINE = textwrap.dedent(
    """
    import contextlib, io, sys
    from services.cli import main

    RECORDING = sys.argv[1]

    commands = [
        ["parse", "navigate to the car"],
        ["perceive", "--json"],
        ["ground", "--no-path-cost", "navigate to the car behind the grass"],
        ["plan", "--json", "navigate covertly left of the building to the car"],
        ["score-path", "--term", "quickly", "--path", "[[10, 0], [10, 2.5]]"],
        ["teach", "--list"],
        ["recording", "info", RECORDING],
    ]
    loaded = []
    for argv in commands:
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(argv) == 0, argv
        loaded.append(sorted(m for m in sys.modules if m.split(".")[0] in ("zenoh", "services", "common")))
    print(repr(loaded))
    """
)


def test_offline_commands_load_neither_zenoh_nor_the_bus_nor_other_commands():
    recording = min((REPO / "recordings").glob("*.mcap"))
    result = subprocess.run(
        [sys.executable, "-c", OFFLINE, str(recording)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    parse, *_, everything = ast.literal_eval(result.stdout)
    assert not any(within(m, "zenoh") or within(m, "common.bus") for m in everything), everything
    assert not any(within(m, maker) for m in everything for maker in ISOLATED)
    # `tbsnav parse` loads the language and the table of subcommands, nothing of the services.
    assert [m for m in parse if within(m, "services")] == ["services", "services.cli"]


def test_the_wire_records_load_no_geometry():
    """A client of the bus (the chat, a recorder) decodes messages without shapely or numpy."""
    probe = "import sys, common.codec; print(sorted(m for m in ('shapely', 'numpy') if m in sys.modules))"
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, timeout=60, check=False
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
