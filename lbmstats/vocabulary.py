"""The words of the core, written once: decisions, metrics, modes, nulls, tests, corrections, priors.

Each word set is a ``Literal`` type (for signatures; mypy checks callers) and a tuple of its values
read off the type with ``typing.get_args`` (for validation, error messages and CLI choices), so a
value is spelled in one place. The values are the strings of the JSON interface and the CLI
(docs/json.md); they never change, only gain members.

``Interval`` is the named ``(low, high)`` every credible or confidence interval of the core is
returned as; it unpacks and indexes like the tuple it replaced.

This module imports nothing heavy: the CLIs read their choices from it at start-up.
"""

from __future__ import annotations

from enum import Enum
from typing import Final, Literal, NamedTuple, get_args

__all__ = [
    "A_BETTER", "B_BETTER", "BATCH_CORRECTIONS", "CORRECTIONS", "DECISIONS", "DEFAULT_TC_PRIOR",
    "INTERVAL_KINDS", "METRICS", "METRIC_CHOICES", "MODES", "NULLS", "PAIR_TESTS", "SUCCESS_TESTS",
    "TC_PRIOR_NAMES", "UNDECIDED", "BatchCorrection", "choice_enum", "Correction", "Decision", "Interval",
    "IntervalKind", "Metric", "MetricChoice", "Mode", "Null", "PairTest", "SuccessTest", "TcPriorName",
]

Decision = Literal["a>b", "b>a", "undecided"]
"""What a pairwise test concludes: a is better, b is better, or no difference shown at its level."""
DECISIONS: Final[tuple[Decision, ...]] = get_args(Decision)
A_BETTER: Final[Decision] = "a>b"
B_BETTER: Final[Decision] = "b>a"
UNDECIDED: Final[Decision] = "undecided"

Metric = Literal["success", "task_completion"]
"""What one group result is about: the success rate, or the mean task completion."""
METRICS: Final[tuple[Metric, ...]] = get_args(Metric)

MetricChoice = Literal["auto", "success", "task_completion", "both"]
"""What `compare` is asked for: one metric, both, or auto (both when the table has task completion)."""
METRIC_CHOICES: Final[tuple[MetricChoice, ...]] = get_args(MetricChoice)

Mode = Literal["strict", "per-direction"]
"""Lai calibration: strict bounds P(a>b) + P(b>a); per-direction bounds each side on its own."""
MODES: Final[tuple[Mode, ...]] = get_args(Mode)

Null = Literal["independent", "discordant"]
"""Lai null: equal policies with independent outcomes within a pair (worst case p = 1/2), or any
dependence within a pair (calibrated as if every pair were discordant)."""
NULLS: Final[tuple[Null, ...]] = get_args(Null)

SuccessTest = Literal["lai", "barnard", "mcnemar"]
"""The test of the success rates of two policies: Lai (sequential, paired), Barnard's exact test
(unpaired) or McNemar's exact test (paired)."""
SUCCESS_TESTS: Final[tuple[SuccessTest, ...]] = get_args(SuccessTest)

PairTest = Literal["lai", "barnard", "mcnemar", "welch"]
"""The test a pair result was decided by: a success test, or Welch's t-test (task completion)."""
PAIR_TESTS: Final[tuple[PairTest, ...]] = get_args(PairTest)

Correction = Literal["bonferroni", "holm", "shaffer"]
"""The family-wise correction over a group's pairs (docs/lai.md for the sequential forms)."""
CORRECTIONS: Final[tuple[Correction, ...]] = get_args(Correction)

BatchCorrection = Literal["bonferroni", "holm"]
"""The corrections of statsmodels' multipletests that lbmstats.pairtests.adjust applies."""
BATCH_CORRECTIONS: Final[tuple[BatchCorrection, ...]] = get_args(BatchCorrection)

TcPriorName = Literal["perks", "uniform", "bootstrap"]
"""The named priors of the mean task completion (lbmstats.posteriors.TC_PRIORS says what each is)."""
TC_PRIOR_NAMES: Final[tuple[TcPriorName, ...]] = get_args(TcPriorName)
DEFAULT_TC_PRIOR: Final[TcPriorName] = "perks"

IntervalKind = Literal["equal-tailed", "hdi"]
"""Credible interval rule: equal posterior mass in each tail, or the highest density interval."""
INTERVAL_KINDS: Final[tuple[IntervalKind, ...]] = get_args(IntervalKind)


class Interval(NamedTuple):
    """A credible or confidence interval [low, high]; unpacks as ``low, high = interval``."""

    low: float
    high: float


def choice_enum(name: str, values: tuple[str, ...]) -> type[Enum]:
    """The str Enum a typer option offers as its choices: one member per value, named after it
    ('-' read as '_'), so that a CLI spells no value of its own."""
    return Enum(name, [(v.replace("-", "_"), v) for v in values], type=str)  # type: ignore[return-value]
