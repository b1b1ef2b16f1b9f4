"""`lbmstats plan`: fix everything about a blind session before its first rollout.

The plan draws a 256-bit secret from the operating system's cryptographic source (`secrets`) and
derives from it, by the documented derivation of integrity.py: k distinct blind codes (one per
policy, for the whole session, so each code's posterior can be shown), and one random run order
per bundle. It computes the Bonferroni level alpha/(k(k-1)/2) of each pair and freezes the Lai
boundary for n_max = number of bundles, so the decision rule cannot change after the session starts.

Blindness: two files are written. The operator's session file holds the codes, the run orders and
a commitment to the mapping, nothing that tells which code is which policy. The scientist's key
file (0600) holds the secret and the mapping; `unblind` needs it. The secret reproduces the codes
and run orders, so an auditor holding the key can recompute them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from lbmstats.multiplicity import bonferroni_pair_level
from lbmstats.session import integrity
from lbmstats.session.errors import SessionError
from lbmstats.session.integrity import CODE_DIGITS, CODE_LETTERS, all_codes, draw_codes_and_orders  # noqa: F401
from lbmstats.session.store import create_session, utc_now
from lbmstats.vocabulary import Correction, Mode

MAX_POLICIES = 20


def default_key_path(session_path: str | os.PathLike[str]) -> Path:
    """Where the key file of a session goes by default: session.lbms -> session.key beside it.

    Parameters
    ----------
    session_path : str or os.PathLike
        The session file.

    Returns
    -------
    Path
        The key file's path (hand it to the scientist, not to operators).
    """
    p = Path(session_path)
    return p.with_suffix(".key") if p.suffix.lower() != ".key" else p.with_name(p.name + ".key")


def load_rubric(path: str | os.PathLike[str]) -> list[str]:
    """Milestone names from a YAML/JSON file: a list of names, or a mapping with key `milestones`.

    Parameters
    ----------
    path : str or os.PathLike
        The rubric file (entries may be names or mappings with a ``name``).

    Returns
    -------
    list of str
        The milestone names, stripped, in file order.

    Raises
    ------
    SessionError
        No such file, not YAML/JSON, empty, an empty name, or a name twice.
    """
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise SessionError(f"{path}: no such rubric file") from None
    except (yaml.YAMLError, UnicodeDecodeError, IsADirectoryError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise SessionError(f"{path}: not a YAML/JSON rubric ({first})") from None
    if isinstance(data, dict):
        if "milestones" not in data:
            raise SessionError(f"{path}: rubric mapping needs a 'milestones' list")
        data = data["milestones"]
    if not isinstance(data, list) or not data:
        raise SessionError(f"{path}: rubric must be a non-empty list of milestone names")
    names = []
    for i, x in enumerate(data, start=1):
        if isinstance(x, dict) and "name" in x:
            x = x["name"]
        if not isinstance(x, str) or not x.strip():
            raise SessionError(f"{path}: milestone {i} is not a non-empty name")
        names.append(x.strip())
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise SessionError(f"{path}: milestone '{dup}' appears twice")
    return names


def load_initial_conditions(path: str | os.PathLike[str], n_bundles: int) -> list[str]:
    """Initial-condition ids, one per bundle: a text file (one id a line, # comments) or a YAML/JSON list.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    n_bundles : int
        Bundles of the session; the first n_bundles ids are used.

    Returns
    -------
    list of str
        One id per bundle.

    Raises
    ------
    SessionError
        Unreadable, an empty or repeated id, or fewer ids than bundles.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise SessionError(f"{path}: no such initial-conditions file") from None
    except (UnicodeDecodeError, IsADirectoryError) as e:
        raise SessionError(f"{path}: cannot read initial conditions ({type(e).__name__})") from None
    if p.suffix.lower() in (".yaml", ".yml", ".json"):
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise SessionError(f"{path}: not YAML/JSON ({str(e).splitlines()[0]})") from None
        if not isinstance(data, list):
            raise SessionError(f"{path}: expected a list of initial-condition ids")
        ids = [str(x).strip() for x in data]
    else:
        ids = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    for i, x in enumerate(ids, start=1):
        if not x:
            raise SessionError(f"{path}: initial condition {i} is empty")
    if len(set(ids)) != len(ids):
        dup = next(x for x in ids if ids.count(x) > 1)
        raise SessionError(f"{path}: initial condition '{dup}' appears twice")
    if len(ids) < n_bundles:
        raise SessionError(f"{path}: {len(ids)} initial conditions for {n_bundles} bundles (need one per bundle)")
    return ids[:n_bundles]


def bonferroni_alpha(alpha: float, k: int) -> float:
    """Per-pair level: the family-wise alpha split over the k(k-1)/2 pairs
    (`lbmstats.multiplicity.bonferroni_pair_level`).

    Parameters
    ----------
    alpha : float
        Family-wise error rate of the session's pairwise tests.
    k : int
        Policies in the session.

    Returns
    -------
    float
        alpha / (k(k-1)/2).
    """
    return bonferroni_pair_level(alpha, k)


def make_plan(path: str | os.PathLike[str], policies: Sequence[str], task: str, n_bundles: int,
              alpha: float = 0.05, rubric: Sequence[str] | None = None,
              initial_conditions: Sequence[str] | None = None, condition: str = "nominal",
              mode: Mode = "strict", correction: Correction = "bonferroni", key_path: str | os.PathLike[str] | None = None,
              secret: bytes | None = None) -> dict[str, Any]:
    """Create the session file and the key file; returns the (JSON-able) plan values stored.

    Both files are created exclusively (never over an existing file), and nothing is left behind
    when writing fails.

    Parameters
    ----------
    path : str or os.PathLike
        The operator's session file.
    policies : sequence of str
        The policies compared (2 to MAX_POLICIES distinct names); each gets a blind code.
    task : str
        The task evaluated.
    n_bundles : int
        n_max: bundles (one rollout of every policy each, in a random order) at most.
    alpha : float
        Family-wise error rate over the k(k-1)/2 pairwise Lai tests.
    rubric : sequence of str or None
        Milestone names (task completion is the fraction reached); None for success only.
    initial_conditions : sequence of str or None
        One initial-condition id per bundle; default ic-001, ic-002, ...
    condition : str
        The evaluation condition recorded in the plan.
    mode : {"strict", "per-direction"}
        Lai calibration: strict bounds P(a>b) + P(b>a) under the null; per-direction each side.
    correction : {"bonferroni", "holm", "shaffer"}
        The family-wise correction; every pair starts at the Bonferroni level alpha/(k(k-1)/2)
        with the boundary frozen for n_max = n_bundles.
    key_path : str or os.PathLike or None
        Where the scientist's key goes (default: `default_key_path(path)`).
    secret : bytes or None
        Only for audits and tests that must re-create a plan; by default 32 fresh bytes from `secrets`.

    Returns
    -------
    dict
        The plan (policies, n_max, alpha, alpha_pair, boundary, c, type_one_error, commitments,
        correction, ...), with plan_hash and key_path.

    Raises
    ------
    SessionError
        Bad arguments, an existing file, or a write that fails.
    """
    from lbmstats.lai import LaiTest
    from lbmstats.session.keyfile import key_document, write_key

    policies = [str(p).strip() for p in policies]
    if len(policies) < 2:
        raise SessionError("a session compares at least 2 policies")
    if len(policies) > MAX_POLICIES:
        raise SessionError(f"at most {MAX_POLICIES} policies per session (got {len(policies)})")
    if any(not p for p in policies):
        raise SessionError("empty policy name")
    if len(set(policies)) != len(policies):
        dup = next(p for p in policies if policies.count(p) > 1)
        raise SessionError(f"policy '{dup}' given twice")
    if not task or not task.strip():
        raise SessionError("--task must be a non-empty name")
    if isinstance(n_bundles, bool) or not isinstance(n_bundles, (int, np.integer)) or n_bundles < 1:
        raise SessionError(f"--bundles must be a positive integer (got {n_bundles})")
    if not 0 < alpha < 1:
        raise SessionError(f"--alpha must be in (0, 1) (got {alpha})")
    from lbmstats.sequential_family import FAMILY_CORRECTIONS

    if correction not in FAMILY_CORRECTIONS:
        raise SessionError(f"--correction must be one of {', '.join(FAMILY_CORRECTIONS)} (got {correction})")
    if secret is None:
        secret = integrity.new_secret()
    if not isinstance(secret, bytes) or len(secret) != integrity.SECRET_BYTES:
        raise SessionError(f"the secret must be {integrity.SECRET_BYTES} bytes")
    path = Path(path)
    key_path = Path(key_path) if key_path is not None else default_key_path(path)
    if key_path.resolve() == path.resolve():
        raise SessionError(f"{key_path}: the key file must not be the session file")
    for p in (path, key_path):
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SessionError(f"{p}: cannot create its folder ({e.strerror or type(e).__name__})") from None
        if p.exists():
            raise SessionError(f"{p}: already exists; choose another name (never overwritten)")
    k = len(policies)
    ics = list(initial_conditions) if initial_conditions is not None else \
        [f"ic-{b:0{max(3, len(str(n_bundles)))}d}" for b in range(1, n_bundles + 1)]
    if len(ics) != n_bundles:
        raise SessionError(f"{len(ics)} initial conditions for {n_bundles} bundles")

    session_id = integrity.new_session_id()
    codes, schedule = draw_codes_and_orders(secret, k, int(n_bundles))
    mapping = dict(zip(codes, policies))
    alpha_pair = bonferroni_alpha(alpha, k)
    test = LaiTest(int(n_bundles), alpha=alpha_pair, mode=mode)
    created = utc_now()
    plan = {"task": task.strip(), "policies": sorted(policies), "n_max": int(n_bundles), "alpha": float(alpha),
            "alpha_pair": float(alpha_pair), "mode": mode, "condition": condition,
            "milestones": list(rubric or []), "boundary": [int(v) for v in np.asarray(test.boundary)],
            "c": float(test.c), "type_one_error": float(test.type_one_error), "created_at": created,
            "key_fingerprint": integrity.fingerprint(secret),
            "mapping_commitment": integrity.mapping_commitment(secret, session_id, mapping),
            "correction": correction}
    json.dumps(plan)  # fail here, not half-way through writing, if anything is not JSON-able

    def _write_key(plan_hash: str) -> Path:
        write_key(key_path, key_document(session_id, secret, policies, mapping, plan_hash, created, path.name))
        return key_path

    try:
        plan["plan_hash"] = create_session(path, plan, codes, ics, schedule, session_id, _write_key)
    except OSError as e:  # e.g. a read-only folder or a full disk: nothing was left behind
        raise SessionError(f"{path}: cannot write the session or its key ({e.strerror or type(e).__name__})") from None
    plan["key_path"] = str(key_path)
    return plan
