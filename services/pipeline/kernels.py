"""``tbsnav kernels``: compile every numba kernel once, ahead of need, into the cache every process loads.

Grounding's footprint distances and planning's searches are compiled by
numba with ``cache=True``: the first process that calls a kernel compiles it
(about 45 s in all on a fresh clone, on two cores) and writes the machine
code to numba's on-disk cache; every later process loads it from there (a
second or two). Run ahead of need, by ``make install``'s users (``make
test``, ``make demo``, ``make bench``) and by the systemd unit before
``tbsnav up``, no service's first start compiles, so none comes near its
start limit, and no test or command pays for a compile in its middle.

Where the cache lives is numba's rule, in one place for every process of a
host: ``NUMBA_CACHE_DIR`` when it is set; otherwise ``__pycache__`` beside
each kernel's source when that folder is writable (a checkout, ``make
install``'s editable install); otherwise the user's cache folder
(``~/.cache/numba``), as for a package installed read-only. Services started
with another environment or as another user look elsewhere: warm the cache
in the services' own environment (``docs/running.md`` says how). An entry is
tied to its source file's time stamp and to the CPU, so an edited kernel or
another machine compiles again.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from common.commands import Commands

__all__ = ["KERNEL_MODULES", "KernelState", "kernel_states", "register", "warm"]

KERNEL_MODULES = (
    "services.grounding.footprints",
    "services.planning.around",
    "services.planning.field_dstar",
    "services.planning.grid",
    "services.planning.search",
)
"""Every module with numba kernels (a test checks that no other module of the project has any)."""


@dataclass(frozen=True)
class KernelState:
    """What one kernel of this process holds: signatures loaded from the cache, and compiled here."""

    name: str
    loaded: int
    compiled: int
    cache: str | None
    """The kernel's cache folder, as numba located it (``None`` without ``cache=True``)."""


def warm() -> dict[str, float]:
    """Run grounding's and planning's warm-ups, as their services do before they declare themselves
    alive: each kernel compiled, or loaded from the cache. Returns the seconds each took."""
    from services.grounding.footprints import compile_kernels
    from services.planning.planner import warm_up

    return {"grounding": compile_kernels(), "planning": warm_up()}


def kernel_states() -> list[KernelState]:
    """Every kernel of :data:`KERNEL_MODULES` (imported now if need be), as numba's dispatcher counts.

    A kernel inlined into its callers (``inline="always"``) is never
    called on its own: it shows 0 loaded and 0 compiled.
    """
    import importlib

    from numba.core.registry import CPUDispatcher

    states = []
    for module_name in KERNEL_MODULES:
        module = importlib.import_module(module_name)
        for name, kernel in sorted(vars(module).items()):
            if not isinstance(kernel, CPUDispatcher) or kernel.py_func.__module__ != module_name:
                continue
            stats = kernel.stats
            cache = getattr(kernel._cache, "_cache_path", None)  # numba's locator's choice
            states.append(
                KernelState(
                    f"{module_name}.{name}",
                    loaded=sum(stats.cache_hits.values()),
                    compiled=sum(stats.cache_misses.values()),
                    cache=cache,
                )
            )
    return states


def _run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    seconds = warm()
    states = kernel_states()
    compiled = [s.name for s in states if s.compiled]
    if args.json:
        document = {
            "seconds": {**seconds, "total": time.perf_counter() - start},
            "compiled": compiled,
            "kernels": [asdict(s) for s in states],
        }
        print(json.dumps(document, indent=2))
        return 0
    folders = sorted({s.cache for s in states if s.cache})
    print(f"kernels ready in {time.perf_counter() - start:.1f} s", end=": ")
    if compiled:
        print(f"{len(compiled)} of {len(states)} compiled now and cached")
    else:
        print(f"all {sum(1 for s in states if s.loaded)} called ones loaded from the cache")
    for folder in folders:
        print(f"  cache: {folder}")
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav kernels``."""
    parser = commands.add(
        "kernels",
        description="Compile every numba kernel of grounding and planning now (or load it from the cache), "
        "so that no service's first start and no first command pays for it; say where the cache is.",
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object: seconds, each kernel loaded or compiled"
    )
    parser.set_defaults(run=_run)
