"""Example data that ships with lbmstats.

`example_rollouts.parquet` is a synthetic rollout table made by `scripts/make_example.py` (seed
2025): three policies (single_task, lbm, lbm_finetuned) on four sim tasks under nominal and
distribution_shift conditions, 100 paired trials each, with milestone answers and task completion.
Outcomes are drawn from known per-policy success probabilities with a per-trial difficulty shared by
all policies (so pairs are correlated, as with real initial conditions); the known probabilities are
stored in the table's metadata, so tests can check the analysis against the truth.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def example_path(name: str = "example_rollouts.parquet") -> Path:
    """Path of a file shipped in lbmstats/examples.

    Parameters
    ----------
    name : str
        The file's name (default: the example rollout table of `compare --example`).

    Returns
    -------
    Path
        Its path in the installed package.
    """
    p = resources.files(__name__) / name
    return Path(str(p))
