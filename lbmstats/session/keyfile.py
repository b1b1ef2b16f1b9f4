"""The scientist's key file: the secret of a session and the code -> policy mapping.

`lbmstats plan` writes it beside the operator's session file but as a separate file, created
atomically with permissions 0600 and never overwritten. It is JSON (docs/session-format.md):
format, version, session_id, secret (64 hex digits), fingerprint, policies (in the order given to
`plan`, so codes and run orders can be re-derived from the secret), mapping (code -> policy),
plan_hash (the hash of the plan as created: binds boundary, codes and run orders), created_at.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lbmstats.atomic import temp_file_beside
from lbmstats.session import integrity
from lbmstats.session.errors import SessionError

KEY_FORMAT = "lbmstats-session-key"
KEY_VERSION = 1


@dataclass(frozen=True)
class SessionKey:
    path: Path
    session_id: str
    secret: bytes
    policies: tuple[str, ...]  # in the order given to `plan`
    mapping: dict[str, str]  # code -> policy
    plan_hash: str
    created_at: str

    @property
    def fingerprint(self) -> str:
        return integrity.fingerprint(self.secret)


def key_document(session_id: str, secret: bytes, policies: list[str], mapping: dict[str, str],
                 plan_hash: str, created_at: str, session_file: str) -> dict[str, Any]:
    """The JSON document of a scientist's key file.

    Parameters
    ----------
    session_id : str
        The session's id.
    secret : bytes
        The 32-byte secret (stored as hex, with its fingerprint).
    policies : list of str
        The policies, as given to `plan`.
    mapping : dict of str to str
        Code -> policy.
    plan_hash : str
        The session's plan hash.
    created_at : str
        ISO-8601 UTC time of planning.
    session_file : str
        The session file's name.

    Returns
    -------
    dict
        The key document (format, version, secret, fingerprint, mapping, ...).
    """
    return {"format": KEY_FORMAT, "version": KEY_VERSION, "session_id": session_id,
            "secret": secret.hex(), "fingerprint": integrity.fingerprint(secret),
            "policies": list(policies), "mapping": dict(sorted(mapping.items())),
            "plan_hash": plan_hash, "created_at": created_at, "session_file": session_file,
            "note": "the scientist's key of a blind lbmstats session: keep it from the operators"}


def write_new_file(path: Path, data: bytes, mode: int) -> None:
    """Create `path` with `data` atomically and only if it does not exist.

    The bytes go to a temp file in the same folder (fsynced), which is then hard-linked to `path`:
    link() fails if `path` exists, so of two racing writers exactly one succeeds and the other gets
    SessionError; a reader never sees a partial file. Where the file system has no hard links the
    fallback is check-then-rename (the race is then only narrowed, not closed).

    Parameters
    ----------
    path : Path
        The file to create.
    data : bytes
        Its contents.
    mode : int
        Its permissions (0o600 for a key).

    Raises
    ------
    SessionError
        `path` exists.
    """
    fd, tmp = temp_file_beside(path, mode)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        publish_new(Path(tmp), path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def publish_new(tmp: Path, path: Path) -> None:
    """Give the finished file `tmp` the name `path`, refusing if `path` exists (see write_new_file).

    Parameters
    ----------
    tmp : Path
        The finished temp file, in the same folder.
    path : Path
        The name to give it.

    Raises
    ------
    SessionError
        `path` exists.
    """
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise SessionError(f"{path}: already exists; choose another name (never overwritten)") from None
    except OSError:  # no hard links here (e.g. some network or FAT file systems)
        if path.exists():
            raise SessionError(f"{path}: already exists; choose another name (never overwritten)") from None
        os.replace(tmp, path)
    _fsync_dir(path.parent)


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_key(path: Path, doc: dict[str, Any]) -> None:
    """Write a key document to a new file readable by its owner only (0600); never overwrites.

    Parameters
    ----------
    path : Path
        The key file.
    doc : dict
        From `key_document`.

    Raises
    ------
    SessionError
        `path` exists.
    """
    write_new_file(path, (json.dumps(doc, indent=2) + "\n").encode(), 0o600)


def load_key(path: str | os.PathLike[str]) -> SessionKey:
    """Read and check a key file.

    Parameters
    ----------
    path : str or os.PathLike
        The key file.

    Returns
    -------
    SessionKey
        Session id, secret, policies, mapping, plan hash and creation time.

    Raises
    ------
    SessionError
        One line naming the file: missing, unreadable, foreign, of another version, or damaged
        (including a fingerprint that does not match the secret).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SessionError(f"{p}: no such key file") from None
    except IsADirectoryError:
        raise SessionError(f"{p}: is a folder, not a key file") from None
    except OSError as e:
        raise SessionError(f"{p}: cannot read the key file ({e.strerror or type(e).__name__})") from None
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise SessionError(f"{p}: not an lbmstats session key (not JSON)") from None
    if not isinstance(doc, dict) or doc.get("format") != KEY_FORMAT:
        raise SessionError(f"{p}: not an lbmstats session key (format is not {KEY_FORMAT})")
    if doc.get("version") != KEY_VERSION:
        raise SessionError(f"{p}: key file version {doc.get('version')!r} is not supported (expected {KEY_VERSION})")
    try:
        secret = bytes.fromhex(doc["secret"])
        if len(secret) != integrity.SECRET_BYTES:
            raise ValueError("secret")
        mapping = doc["mapping"]
        policies = doc["policies"]
        if not (isinstance(mapping, dict) and all(isinstance(k, str) and isinstance(v, str)
                                                  for k, v in mapping.items())):
            raise ValueError("mapping")
        if not (isinstance(policies, list) and all(isinstance(x, str) for x in policies)):
            raise ValueError("policies")
        ph = doc["plan_hash"]
        sid = doc["session_id"]
        if not (isinstance(ph, str) and len(ph) == integrity.HASH_HEX and isinstance(sid, str)):
            raise ValueError("plan_hash")
        bytes.fromhex(ph)
    except (KeyError, TypeError, ValueError) as e:
        field = e.args[0] if e.args and isinstance(e.args[0], str) and " " not in e.args[0] else type(e).__name__
        raise SessionError(f"{p}: damaged session key (bad or missing '{field}')") from None
    if doc.get("fingerprint") not in (None, integrity.fingerprint(secret)):
        raise SessionError(f"{p}: damaged session key (its fingerprint does not match its secret)")
    return SessionKey(p, sid, secret, tuple(policies), dict(mapping), ph, str(doc.get("created_at", "")))
