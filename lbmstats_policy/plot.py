"""Loss-curve plot (altair -> PNG through vl-convert), written atomically."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from lbmstats.atomic import atomic_write_bytes

MAX_POINTS = 2000  # points per line in the PNG


def loss_curve_png(losses: Sequence[float], path: str | os.PathLike[str], title: str = "training loss") -> Path:
    """PNG of the per-step training loss (min-SNR-weighted ε-MSE; light) and its moving average (dark), log scale.

    Parameters
    ----------
    losses : sequence of float
        The loss of each optimizer step.
    path : str or os.PathLike
        The PNG file (written atomically).
    title : str
        The chart title.

    Returns
    -------
    Path
        The written file.
    """
    import altair as alt
    import vl_convert as vlc

    loss = np.asarray(losses, dtype=float)
    win = max(1, min(50, len(loss) // 10 or 1))
    smooth = pd.Series(loss).rolling(win, min_periods=1).mean().to_numpy()
    df = pd.DataFrame({"step": np.arange(len(loss)), "loss": loss, "smoothed": smooth})
    if len(df) > MAX_POINTS:  # long runs: mean loss per bin of consecutive steps (altair embeds every row)
        df = df.groupby(df["step"] // -(-len(df) // MAX_POINTS)).agg(
            step=("step", "last"), loss=("loss", "mean"), smoothed=("smoothed", "last"))
    base = alt.Chart(df).encode(x=alt.X("step:Q", title="optimizer step"))
    chart = (
        base.mark_line(opacity=0.25).encode(y=alt.Y("loss:Q", scale=alt.Scale(type="log"), title="weighted ε-MSE"))
        + base.mark_line(color="#1f3b73").encode(y="smoothed:Q")
    ).properties(title=title, width=480, height=260)
    png = vlc.vegalite_to_png(chart.to_json(), scale=2)
    return atomic_write_bytes(path, png)
