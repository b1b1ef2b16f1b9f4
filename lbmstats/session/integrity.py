"""Secrets, commitments and the hash chain of a session (docs/session-format.md, "Integrity").

Everything here is a documented, version-independent derivation from byte strings with SHA-256 and
HMAC-SHA256 (hashlib/hmac of the standard library), so an auditor can recompute it with any tool:

* secret: 32 bytes from `secrets.token_bytes` (the operating system's CSPRNG), kept in the
  scientist's key file only.
* random stream of a label: 64-bit integers u_0, u_1, ... read big-endian, 4 per block, from the
  blocks HMAC-SHA256(secret, "lbmstats stream v1|" + label + "|" + j) for j = 0, 1, ...;
  uniform_below(n) rejects u >= floor(2^64 / n) * n and returns u mod n (exactly uniform).
* codes: a partial Fisher-Yates shuffle of the code pool (A2..Z9) on the stream "codes"; the i-th
  code drawn belongs to the i-th policy as given to `plan`. Run order of bundle b: a Fisher-Yates
  permutation of the sorted codes on the stream "order|b" (independent of which code is which).
* commitment to the mapping: SHA-256("lbmstats mapping commitment v1\\0" + secret + canonical JSON
  of {"session_id", "mapping"}). The secret (fixed length, 256 bits) makes it hiding: with the
  policy names and codes known, the k! candidate mappings cannot be tested without the secret;
  SHA-256 collision resistance makes it binding.
* key fingerprint: the first 16 hex digits of SHA-256("lbmstats key fingerprint v1\\0" + secret).
* plan hash: SHA-256("lbmstats plan v1\\0" + canonical JSON of the tables meta, plan, codes,
  bundles and schedule as stored); entry hash: SHA-256("lbmstats entry v1\\0" + previous hash
  (32 bytes; the plan hash for entry 1) + canonical JSON of the entry's stored values in column
  order). Countersignature at unblinding: HMAC-SHA256(secret, "lbmstats countersign v1\\0" + hash
  of the last entry before the unblind entry).

canonical JSON: json.dumps(sort_keys=True, separators=(",", ":"), ensure_ascii=True,
allow_nan=False), UTF-8.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
from typing import Any, Iterator, Sequence, TypeVar

_T = TypeVar("_T")

SECRET_BYTES = 32
HASH_HEX = 64
# Letters and digits that are hard to confuse when read aloud or handwritten (no I/O/0/1).
CODE_LETTERS = "ABCDEFGHJKLMNPQRSTUVWXYZ"
CODE_DIGITS = "23456789"


def all_codes() -> list[str]:
    """The pool of blind codes, letter then digit (A2 .. Z9, no I/O/0/1), in pool order."""
    return [a + d for a in CODE_LETTERS for d in CODE_DIGITS]


_ENCODER = json.JSONEncoder(sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def canonical(obj: Any) -> bytes:
    """The canonical JSON bytes that every hash of a session is computed over (one reused encoder:
    json.dumps with options builds a new one per call, which dominated verification time).

    Parameters
    ----------
    obj : Any
        A JSON-able value (no NaN or infinity).

    Returns
    -------
    bytes
        UTF-8 of json.dumps(sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False).
    """
    return _ENCODER.encode(obj).encode()


def new_secret() -> bytes:
    """256 bits from the operating system's cryptographic random source."""
    return secrets.token_bytes(SECRET_BYTES)


def new_session_id() -> str:
    """A fresh session id: 32 hex digits from `secrets`."""
    return secrets.token_hex(16)


def _stream(secret: bytes, label: str) -> Iterator[int]:
    j = 0
    while True:
        block = hmac.digest(secret, f"lbmstats stream v1|{label}|{j}".encode(), "sha256")
        for i in range(0, 32, 8):
            yield int.from_bytes(block[i:i + 8], "big")
        j += 1


def _uniform_below(stream: Iterator[int], n: int) -> int:
    limit = (1 << 64) // n * n
    while True:
        u = next(stream)
        if u < limit:
            return u % n


def _shuffle(items: Sequence[_T], stream: Iterator[int], first: int | None = None) -> list[_T]:
    """Fisher-Yates from the front: position i takes a uniform pick of positions i..end; the
    first `first` positions (all by default) form a uniformly random ordered sample."""
    items = list(items)
    n = len(items)
    for i in range(min(n - 1, first if first is not None else n)):
        j = i + _uniform_below(stream, n - i)
        items[i], items[j] = items[j], items[i]
    return items


def draw_codes_and_orders(secret: bytes, k: int, n_bundles: int) -> tuple[list[str], list[list[str]]]:
    """k distinct codes and, per bundle, the run order: a pure function of the secret.

    Parameters
    ----------
    secret : bytes
        The session's 32-byte secret.
    k : int
        Policies; codes[i] belongs to the i-th policy as given to `plan`.
    n_bundles : int
        Bundles.

    Returns
    -------
    codes : list of str
        A partial Fisher-Yates shuffle of the pool on the stream "codes".
    orders : list of list of str
        Per bundle b, a uniformly random permutation of the sorted codes (stream "order|b"),
        independent of which code is which policy.

    Raises
    ------
    ValueError
        k outside [1, pool size].
    """
    pool = all_codes()
    if not 1 <= k <= len(pool):
        raise ValueError(f"k = {k} codes requested from a pool of {len(pool)}")
    codes = _shuffle(pool, _stream(secret, "codes"), first=k)[:k]
    ordered = sorted(codes)
    orders = [_shuffle(ordered, _stream(secret, f"order|{b}")) for b in range(1, n_bundles + 1)]
    return codes, orders


def fingerprint(secret: bytes) -> str:
    """The key fingerprint: the first 16 hex digits of SHA-256 of a tag and the secret.

    Parameters
    ----------
    secret : bytes
        The session's 32-byte secret.

    Returns
    -------
    str
        16 hex digits (identifies a key without revealing it).
    """
    return hashlib.sha256(b"lbmstats key fingerprint v1\0" + secret).hexdigest()[:16]


def mapping_commitment(secret: bytes, session_id: str, mapping: dict[str, str]) -> str:
    """Hiding and binding commitment to the code -> policy mapping (see the module docstring).

    Parameters
    ----------
    secret : bytes
        The session's 32-byte secret.
    session_id : str
        The session's id.
    mapping : dict of str to str
        Code -> policy.

    Returns
    -------
    str
        64 hex digits of SHA-256(tag + secret + canonical JSON of session_id and mapping).
    """
    msg = canonical({"session_id": session_id, "mapping": dict(sorted(mapping.items()))})
    return hashlib.sha256(b"lbmstats mapping commitment v1\0" + secret + msg).hexdigest()


def plan_hash(parts: dict[str, Any]) -> str:
    """The plan hash: SHA-256 of a tag and the canonical JSON of the stored plan tables.

    Parameters
    ----------
    parts : dict
        The tables meta, plan, codes, bundles and schedule as stored.

    Returns
    -------
    str
        64 hex digits (the hash chain's first link).
    """
    return hashlib.sha256(b"lbmstats plan v1\0" + canonical(parts)).hexdigest()


def entry_hash(prev: str, values: Sequence[Any]) -> str:
    """The hash of a log entry, chained to the previous one.

    Parameters
    ----------
    prev : str
        The previous entry's hash (the plan hash for entry 1), hex.
    values : sequence
        The entry's stored values in column order.

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(b"lbmstats entry v1\0" + bytes.fromhex(prev) + canonical(list(values))).hexdigest()


def entry_hashes_ok(prev: str, rows: Sequence[Sequence[Any]]) -> int | None:
    """Verify a run of stored rows (values..., hash) chained from `prev`.

    Parameters
    ----------
    prev : str
        The hash before the first row, hex.
    rows : sequence of sequence
        The stored rows, the hash last.

    Returns
    -------
    int or None
        The index of the first row whose hash does not match (or cannot be computed), None when
        all match.
    """
    enc = _ENCODER.encode
    sha = hashlib.sha256
    tag = b"lbmstats entry v1\0"
    for i, r in enumerate(rows):
        try:
            h = sha(tag + bytes.fromhex(prev) + enc(list(r[:-1])).encode()).hexdigest()
        except (ValueError, TypeError):  # e.g. a value edited to NaN/inf
            return i
        if h != r[-1]:  # not secret: a plain comparison
            return i
        prev = h
    return None


def countersign(secret: bytes, head: str) -> str:
    """The countersignature at unblinding: HMAC-SHA256 keyed with the secret over the log head.

    Parameters
    ----------
    secret : bytes
        The session's 32-byte secret.
    head : str
        Hash of the last entry before the unblind entry, hex.

    Returns
    -------
    str
        64 hex digits (only a key holder can produce it).
    """
    return hmac.new(secret, b"lbmstats countersign v1\0" + bytes.fromhex(head), "sha256").hexdigest()


def same(a: str, b: str) -> bool:
    """Constant-time comparison of two hex digests (hmac.compare_digest).

    Parameters
    ----------
    a, b : str
        The digests.

    Returns
    -------
    bool
        Whether they are equal.
    """
    return hmac.compare_digest(str(a), str(b))
