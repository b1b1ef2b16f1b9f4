"""Small on-disk JSON cache for expensive, deterministic calibrations.

Entries are keyed by a JSON-serialisable dict (which must include a format version chosen by the
caller).  The file name is a SHA-256 of the canonical key, and the key itself is stored inside the
file and compared on load, so a hash collision or a stale/corrupt file can never be mistaken for a
valid entry: anything unreadable is reported as a miss and the caller recomputes.

The directory is taken from the environment variable ``LBMSTATS_CACHE_DIR`` (read at every call, so
tests can redirect it), defaulting to ``~/.cache/lbmstats``.  Writes are atomic (temporary file in the
same directory + ``os.replace``); a cache that cannot be written is silently skipped, since the cache
is only an accelerator, never a source of truth.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from lbmstats.atomic import atomic_write

ENV_VAR = "LBMSTATS_CACHE_DIR"


def cache_dir() -> Path:
    """Directory that holds cache files (not created by this function)."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "lbmstats"


def _canonical(key: dict[str, Any]) -> str:
    return json.dumps(key, sort_keys=True, separators=(",", ":"))


def cache_path(namespace: str, key: dict[str, Any]) -> Path:
    """Path of the cache file for ``key`` inside ``namespace``.

    Parameters
    ----------
    namespace : str
        The calculation's folder (e.g. ``"lai"``).
    key : dict
        JSON-able inputs that determine the value (hashed canonically).

    Returns
    -------
    Path
        ``<cache dir>/<namespace>/<first 32 hex digits of SHA-256 of the key>.json``.
    """
    digest = hashlib.sha256(_canonical(key).encode()).hexdigest()[:32]
    return cache_dir() / namespace / f"{digest}.json"


def load(namespace: str, key: dict[str, Any]) -> dict[str, Any] | None:
    """The stored value for ``key``, or None on a miss or an unreadable/corrupt file.

    A file whose stored key differs from ``key`` (a hash collision or an edit) is a miss.

    Parameters
    ----------
    namespace : str
        The calculation's folder (e.g. ``"lai"``).
    key : dict
        JSON-able inputs that determine the value (hashed canonically).

    Returns
    -------
    dict or None
        The value.
    """
    path = cache_path(namespace, key)
    try:
        with open(path, encoding="utf-8") as fh:
            payload = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(payload, dict) or payload.get("key") != json.loads(_canonical(key)):
        return None
    value = payload.get("value")
    return value if isinstance(value, dict) else None


def store(namespace: str, key: dict[str, Any], value: dict[str, Any]) -> Path | None:
    """Atomically write ``value`` for ``key``.

    Parameters
    ----------
    namespace : str
        The calculation's folder (e.g. ``"lai"``).
    key : dict
        JSON-able inputs that determine the value (hashed canonically).
    value : dict
        JSON-able result of the calculation.

    Returns
    -------
    Path or None
        The file, or None if the cache is unwritable (the caller goes on without it).
    """
    path = cache_path(namespace, key)
    text = json.dumps({"key": key, "value": value}, sort_keys=True)
    try:
        return atomic_write(path, lambda f: f.write(text.encode("utf-8")))
    except OSError:
        return None
