"""Resume cache: finished chunks kept as validated Parquet in `<out>.chunks/`, written atomically.

A chunk's file name is its key (configuration hash, campaign seed, trial range), so a rerun of the
same campaign, on any executor or cluster, finds exactly the chunks it already finished; a crash
mid-chunk leaves no file (atomic write), so that chunk is simply rerun.
"""
from __future__ import annotations

import os
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from .table import finalize

if TYPE_CHECKING:
    from .chunks import Chunk


class ChunkCache:
    """Finished chunks of one campaign output."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    @classmethod
    def for_output(cls, out: str | os.PathLike) -> ChunkCache:
        """The cache of a campaign written to `out`: the folder `<out>.chunks/` (created).

        Parameters
        ----------
        out : str or os.PathLike
            The rollout table's path.

        Returns
        -------
        ChunkCache
            The cache.
        """
        cache = cls(Path(str(out) + ".chunks"))
        cache.folder.mkdir(parents=True, exist_ok=True)
        return cache

    def path(self, chunk: Chunk) -> Path:
        """Where the chunk's rows are cached.

        Parameters
        ----------
        chunk : Chunk
            The chunk (its key names the files).

        Returns
        -------
        Path
            ``<folder>/<key>.parquet``.
        """
        return self.folder / f"{chunk.key}.parquet"

    def predicates(self, chunk: Chunk) -> Path:
        """Where the chunk's per-step predicates are cached.

        Parameters
        ----------
        chunk : Chunk
            The chunk (its key names the files).

        Returns
        -------
        Path
            ``<folder>/<key>.predicates.parquet``.
        """
        return self.folder / f"{chunk.key}.predicates.parquet"

    def load(self, chunk: Chunk, predicates: bool = False) -> pd.DataFrame | None:
        """The finished chunk's rows (validated), or None when it must run (again).

        Parameters
        ----------
        chunk : Chunk
            The chunk (its key names the files).
        predicates : bool
            The campaign records predicates: a chunk without its predicates file must rerun.

        Returns
        -------
        pandas.DataFrame or None
            The finalized rows, or None.
        """
        from lbmstats.schema import RolloutTableWarning, read_rollouts

        path = self.path(chunk)
        if not path.exists() or (predicates and not self.predicates(chunk).exists()):
            return None
        # the plausibility warnings (e.g. success=false at task_completion 1) name a chunk file the
        # user never chose; the campaign's table is validated, and warns, once as a whole
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RolloutTableWarning)
            return finalize(read_rollouts(path))

    def split(self, chunks: Iterable[Chunk], predicates: bool = False,
              ) -> tuple[dict[str, pd.DataFrame], list[Chunk]]:
        """Finished chunks and chunks still to run.

        Parameters
        ----------
        chunks : iterable of Chunk
            The campaign's chunks.
        predicates : bool
            As in `load`.

        Returns
        -------
        done : dict of str to pandas.DataFrame
            Rows of the finished chunks by chunk key.
        todo : list of Chunk
            The chunks to run.
        """
        done: dict[str, pd.DataFrame] = {}
        todo = []
        for ch in chunks:
            df = self.load(ch, predicates)
            if df is None:
                todo.append(ch)
            else:
                done[ch.key] = df
        return done, todo

    def write(self, chunk: Chunk, df: pd.DataFrame) -> None:
        """Cache a finished chunk's rows (validated, atomic).

        Parameters
        ----------
        chunk : Chunk
            The chunk (its key names the files).
        df : pandas.DataFrame
            Its rows.
        """
        from lbmstats.schema import RolloutTableWarning, write_rollouts

        with warnings.catch_warnings():  # as in `load`: the whole table warns once, not each chunk
            warnings.simplefilter("ignore", RolloutTableWarning)
            write_rollouts(df, self.path(chunk))
