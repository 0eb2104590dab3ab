"""Where sessions and models live, and small settings shared by the CLI and the UI.

Sessions: ``--sessions-dir DIR``, else ``$TEACHTOOL_SESSIONS``, else ``./sessions``.
Models:   ``--models-dir DIR``,   else ``$TEACHTOOL_MODELS``,   else ``./models``.
"""

from __future__ import annotations

import os
from pathlib import Path


def sessions_dir(override: str | os.PathLike | None = None) -> Path:
    """The folder holding sessions (not created here)."""
    if override:
        return Path(override)
    env = os.environ.get("TEACHTOOL_SESSIONS")
    return Path(env) if env else Path("sessions")


def models_dir(override: str | os.PathLike | None = None) -> Path:
    """The folder holding models (not created here)."""
    if override:
        return Path(override)
    env = os.environ.get("TEACHTOOL_MODELS")
    return Path(env) if env else Path("models")


def resolve_session(arg: str, override: str | os.PathLike | None = None) -> Path:
    """A session argument is a name in the sessions folder or a path to a session folder.

    A path (contains a separator, or exists as given) wins over a name."""
    p = Path(arg)
    if p.is_dir() and (p / "session.toml").exists():
        return p
    cand = sessions_dir(override) / arg
    if cand.is_dir():
        return cand
    if os.sep in arg or p.exists():
        return p
    return cand


def resolve_model(arg: str, override: str | os.PathLike | None = None) -> Path:
    """A model argument is a path to a ``.pt`` file, or a name in the models folder (``.pt``
    added when missing)."""
    p = Path(arg)
    if p.exists():
        return p
    name = arg if arg.endswith(".pt") else arg + ".pt"
    return models_dir(override) / name
