"""The base of every error caused by what a person gave us (a scene file, TBS text, a flag)."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(ValueError):
    """An error in user input, reported as one clear message and exit status 2, never a traceback.

    Subclasses: :class:`common.scene.SceneError`, the TBS parser's errors, and
    any command-line value a subcommand refuses.
    """
