"""Compact Letter Display (CLD) of a set of pairwise significance decisions.

Two policies share a letter if and only if they were *not* declared significantly different.
The letters come from Piepho's (2004) insert-and-absorb algorithm, whose result is exactly the
set of maximal cliques of the "not separated" graph; see docs/cld.md.

Naming: policies are ranked by mean, best first (ties keep the order of `policies`); letters
are named in the order of the best-ranked policy carrying them (ties between letters broken by
the next-best member, and so on), so the best policy always carries "a".  After "z" come "aa",
"ab", ..., "az", "ba", ... (bijective base 26).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Sequence

__all__ = ["compact_letter_groups", "compact_letters", "insert_absorb", "letter_name"]


def letter_name(index: int) -> str:
    """Name of the letter number `index` (0-based): a..z, then aa, ab, ..., az, ba, ..., zz, aaa, ...

    Parameters
    ----------
    index : int
        The letter's 0-based position in naming order (0 is "a", 26 is "aa").

    Returns
    -------
    str
        The name in bijective base 26.

    Raises
    ------
    ValueError
        If `index` is negative.
    """
    if index < 0:
        raise ValueError(f"letter index must be >= 0, got {index}")
    chars = []
    k = index + 1  # bijective base 26: digits 1..26 map to a..z
    while k > 0:
        k, r = divmod(k - 1, 26)
        chars.append(chr(ord("a") + r))
    return "".join(reversed(chars))


def insert_absorb(n: int, separated: Iterable[tuple[int, int]]) -> list[int]:
    """Piepho's insert-and-absorb on items 0..n-1; returns the letter columns as bit masks.

    Start with one column holding every item.  For each separated pair (i, j), every column that
    holds both is replaced by two copies, one without i and one without j (insert); then columns
    contained in another column are dropped (absorb).  By induction over the pairs the columns
    are the maximal cliques of the graph whose edges are the pairs not (yet) separated.

    Parameters
    ----------
    n : int
        Number of items (policies), numbered 0..n-1.
    separated : iterable of (int, int)
        The pairs (i, j) declared significantly different, as item numbers (i != j).

    Returns
    -------
    list of int
        The letter columns: bit k of a column is set when item k carries that letter. Two items
        share a column iff their pair is not in `separated`. Empty for n = 0.
    """
    columns: list[int] = [(1 << n) - 1] if n > 0 else []
    for i, j in separated:
        both = (1 << i) | (1 << j)
        split = [c for c in columns if c & both == both]
        if not split:
            continue
        kept = [c for c in columns if c & both != both]
        new: list[int] = []
        for c in split:
            new.append(c & ~(1 << i))
            new.append(c & ~(1 << j))
        # Untouched columns stay maximal (each was not inside any old column, and every new
        # column lies inside an old one), so only the new columns can be absorbed.
        new = list(dict.fromkeys(new))  # drop duplicates, keep order
        survivors = [c for c in new
                     if not any(c != d and c & d == c for d in kept)
                     and not any(c != d and c & d == c for d in new)]
        columns = kept + survivors
    return columns


def _validate(policies: Sequence[str], means: Sequence[float],
              separated_pairs: Iterable[tuple[str, str]]) -> tuple[list[str], list[float], list[tuple[int, int]]]:
    names = list(policies)
    vals = list(means)
    if len(names) != len(vals):
        raise ValueError(f"got {len(names)} policies but {len(vals)} means")
    index: dict[Hashable, int] = {}
    for k, p in enumerate(names):
        if p in index:
            raise ValueError(f"duplicate policy name {p!r}")
        index[p] = k
    out_means = []
    for p, m in zip(names, vals):
        try:
            f = float(m)
        except (TypeError, ValueError):
            raise ValueError(f"mean of policy {p!r} is {m!r}, not a number") from None
        if math.isnan(f):
            raise ValueError(f"mean of policy {p!r} is NaN")
        out_means.append(f)
    pairs: list[tuple[int, int]] = []
    for pair in separated_pairs:
        try:
            a, b = pair
        except (TypeError, ValueError):
            raise ValueError(f"separated pair {pair!r} is not a pair of policy names") from None
        for x in (a, b):
            if x not in index:
                raise ValueError(f"separated pair {pair!r} names unknown policy {x!r}")
        if a == b:
            raise ValueError(f"separated pair {pair!r} pairs policy {a!r} with itself")
        pairs.append((index[a], index[b]))
    return names, out_means, pairs


def compact_letter_groups(policies: Sequence[str], means: Sequence[float],
                          separated_pairs: Iterable[tuple[str, str]]) -> dict[str, tuple[str, ...]]:
    """Like `compact_letters`, but each policy's letters as a tuple of names (unambiguous past "z").

    Parameters
    ----------
    policies : sequence of str
        The policy names (distinct).
    means : sequence of float
        Each policy's mean (same order as `policies`), used only to rank and name the letters:
        the best mean gets "a"; ties keep the order of `policies`.
    separated_pairs : iterable of (str, str)
        Unordered pairs of policy names declared significantly different (any order; repeats
        are harmless).

    Returns
    -------
    dict of str to tuple of str
        For each policy its letters in naming order; two policies share a letter iff their pair
        is not in `separated_pairs`. Empty for no policies.

    Raises
    ------
    ValueError
        For a length mismatch, duplicate policy names, a mean that is not a number or is NaN,
        a pair that is not a pair of names, an unknown policy in a pair, or a policy paired with
        itself.
    """
    names, vals, pairs = _validate(policies, means, separated_pairs)
    n = len(names)
    if n == 0:
        return {}
    # rank: best mean first; Python's sort is stable, so ties keep the order of `policies`
    order = sorted(range(n), key=lambda k: -vals[k])
    rank = [0] * n
    for r, k in enumerate(order):
        rank[k] = r
    # work in rank space so that bit r is the r-th best policy
    ranked_pairs = sorted({(min(rank[i], rank[j]), max(rank[i], rank[j])) for i, j in pairs})
    columns = insert_absorb(n, ranked_pairs)

    def members(c: int) -> tuple[int, ...]:
        return tuple(r for r in range(n) if c >> r & 1)

    # letters in order of their best member, then next-best, ... (columns are distinct sets)
    columns.sort(key=members)
    letters: list[list[str]] = [[] for _ in range(n)]
    for li, c in enumerate(columns):
        name = letter_name(li)
        for r in members(c):
            letters[order[r]].append(name)
    return {names[k]: tuple(letters[k]) for k in range(n)}


def compact_letters(policies: Sequence[str], means: Sequence[float],
                    separated_pairs: Iterable[tuple[str, str]]) -> dict[str, str]:
    """Compact letter display: for each policy a string of letters, e.g. "a", "ab", "b".

    Two policies share a letter iff their pair is not in `separated_pairs`.  The best mean gets
    "a"; each policy's letters are listed in naming order (a < b < ... < z < aa). Past 26
    letters, names have two characters and the concatenation is ambiguous; use
    `compact_letter_groups` for the letters as tuples.

    Parameters
    ----------
    policies : sequence of str
        The policy names (distinct).
    means : sequence of float
        Each policy's mean (same order as `policies`), used only to rank and name the letters;
        ties keep the order of `policies`.
    separated_pairs : iterable of (str, str)
        Unordered pairs (a, b) of policy names declared significantly different (any order;
        repeats are harmless).

    Returns
    -------
    dict of str to str
        For each policy the concatenation of its letters.

    Raises
    ------
    ValueError
        For a length mismatch, duplicate policy names, a mean that is not a number or is NaN, a
        pair that is not a pair of names, an unknown policy in a pair, or a policy paired with
        itself.
    """
    return {p: "".join(ls) for p, ls in compact_letter_groups(policies, means, separated_pairs).items()}
