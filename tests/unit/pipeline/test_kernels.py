"""The numba kernels: every one warmed by `tbsnav kernels`, and a fresh process after it compiles none."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from support import REPO

from services.pipeline.kernels import KERNEL_MODULES, kernel_states

pytestmark = pytest.mark.unit


def test_every_module_with_numba_kernels_is_warmed() -> None:
    """A kernel in a module the warm-up does not know would be compiled in the middle of a command."""
    with_kernels = set()
    for root in ("common", "services"):
        for path in (REPO / root).rglob("*.py"):
            if re.search(r"^\s*@(numba\.)?njit\b", path.read_text(encoding="utf-8"), re.MULTILINE):
                with_kernels.add(".".join(path.relative_to(REPO).with_suffix("").parts))
    assert with_kernels == set(KERNEL_MODULES)
    assert len(kernel_states()) >= 20


def test_after_the_warm_step_a_fresh_process_loads_every_kernel_and_compiles_none() -> None:
    """The session's warm-up (tests/conftest.py, as `make install` does) filled numba's cache: a new
    process's warm-ups, the ones grounding and planning run at start, load each kernel from it."""
    result = subprocess.run(
        [sys.executable, "-m", "services.cli", "kernels", "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["compiled"] == [], f"compiled at start, not loaded from the cache: {report['compiled']}"
    loaded = {k["name"] for k in report["kernels"] if k["loaded"]}
    for kernel in (
        "services.grounding.footprints._envelope_gaps",
        "services.grounding.footprints.relative_gaps",
        "services.planning.search._search8",
        "services.planning.field_dstar._field_dstar",
        "services.planning.around._arrivals",
    ):
        assert kernel in loaded, kernel
    assert all(k["cache"] for k in report["kernels"])  # each one cached on disk (cache=True)
