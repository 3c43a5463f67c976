"""The systemd unit template runs a `tbsnav up` command line that tbsnav accepts, for either host."""

from __future__ import annotations

import configparser
import re
import shlex

import pytest
from support import REPO

from services.cli import build

pytestmark = pytest.mark.unit

UNIT = REPO / "deploy" / "systemd" / "tbsnav@.service"
ENV = REPO / "deploy" / "systemd" / "tbsnav.env"


def unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(interpolation=None, strict=False)
    parser.optionxform = str  # systemd's keys are case-sensitive
    parser.read(UNIT)
    return parser


def environment(flags: str) -> dict[str, str]:
    values = dict(
        line.split("=", 1) for line in ENV.read_text().splitlines() if line and not line.startswith("#")
    )
    return {**values, "TBSNAV_FLAGS": flags}


def exec_start(host: str, env: dict[str, str]) -> list[str]:
    """ExecStart as systemd runs it: %i the instance, ${X} one word, $X split on spaces."""
    line = unit()["Service"]["ExecStart"].replace("%i", host)
    words = []
    for word in shlex.split(line):
        if match := re.fullmatch(r"\$(\w+)", word):
            words.extend(env[match[1]].split())
        else:
            words.append(re.sub(r"\$\{(\w+)\}", lambda m: env[m[1]], word))
    return words


# The flags the env file's comments suggest, as a person would uncomment them.
EXAMPLES = {
    "robot": ["", "--secure /var/lib/tbsnav/secure"],
    "laptop": ["--robot-router tcp/192.168.1.10:7447 --secure /var/lib/tbsnav/secure"],
}


@pytest.mark.parametrize(("host", "flags"), [(h, f) for h, fs in EXAMPLES.items() for f in fs])
def test_the_unit_s_command_line_is_tbsnav_up_of_that_host(host, flags):
    words = exec_start(host, environment(flags))
    assert words[0] == "/opt/tbsnav/.venv/bin/tbsnav" and words[1] == "up"
    args = build("up").parse_args(words[1:])
    assert args.profile == host and args.robot == "robot1" and args.log_dir == "/var/log/tbsnav"
    for flag in flags.split()[::2]:
        assert flag in ENV.read_text(), flag
    assert unit()["Service"]["KillSignal"] == "SIGTERM" and unit()["Service"]["Restart"] == "always"


def test_the_kernels_are_compiled_before_tbsnav_up_into_a_folder_the_unit_may_write():
    """ExecStartPre warms numba's cache where the services will look (NUMBA_CACHE_DIR, the same
    environment), and that folder is one of the unit's writable paths (/opt/tbsnav is read-only to it)."""
    service = unit()["Service"]
    words = shlex.split(service["ExecStartPre"])
    assert words[0] == "/opt/tbsnav/.venv/bin/tbsnav" and words[1:] == ["kernels"]
    assert build("kernels").parse_args(words[1:]).run is not None
    cache = environment("")["NUMBA_CACHE_DIR"]
    assert any(cache.startswith(path + "/") for path in service["ReadWritePaths"].split()), cache
    assert int(service["TimeoutStartSec"]) >= 120  # a first compile takes about a minute on two cores
