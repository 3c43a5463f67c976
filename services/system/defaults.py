"""What ``tbsnav up``'s flags and the launcher share: the defaults, and the endpoints a deployment file names.

A light module of its own, so that the flags (``cli``) load nothing of the launcher, and the launcher
(``supervisor``, ``profiles``) takes its defaults without importing the flags.
"""

from __future__ import annotations

import json

from common.system import deploy_path
from common.zenoh_flags import endpoints_of

__all__ = ["DEFAULT_CRASH_LIMIT", "DEFAULT_CRASH_WINDOW_S", "DEFAULT_ENDPOINT", "file_endpoints"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where the router of a one-machine system listens (deploy/router.json5) and its services connect."""

DEFAULT_CRASH_LIMIT = 5
"""Exits within the crash window after which a process is left stopped (a crash loop)."""

DEFAULT_CRASH_WINDOW_S = 30.0
"""Seconds over which a process's exits are counted."""


def file_endpoints(profile: str, key: str) -> list[str]:
    """The endpoints a profile's router configuration (deploy/PROFILE.json5) lists under ``key``; Zenoh,
    which reads JSON5, is loaded only now."""
    import zenoh

    conf = zenoh.Config.from_file(str(deploy_path(f"{profile}.json5")))
    try:
        return endpoints_of(json.loads(conf.get_json(key)))
    except (zenoh.ZError, ValueError):
        return []
