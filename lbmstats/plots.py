"""Violin plots of a comparison (Altair / Vega-Lite), in the style of the LBM paper's figures.

One figure per (metric, outer group): a facet cell per task, the pooled "Aggregate" cell first,
in each cell one violin per policy with a black tick at the empirical mean and the Compact Letter
Display letters above it (policies sharing a letter were not shown different at the comparison's
global alpha).  Colours follow one fixed policy order with an explicit colour-scale domain, so a
policy has the same colour in every cell and in every figure made from the same comparison.

What a violin shows (its half-width is proportional to a density, scaled so every violin has
the same maximal width; widths are therefore comparable within a violin, not between violins):
- success, view="posterior": the Beta posterior density of the success rate (uniform prior),
  evaluated analytically on a grid (no sampling), between its 1e-4 and 1 - 1e-4 quantiles.
- task_completion, view="posterior": the Dirichlet posterior of the mean task completion
  (`DirichletMeanPosterior.density`: a KDE of its seeded draws, reflected at the support bounds).
- task_completion, view="raw": the per-rollout task completion values themselves, as a Gaussian
  KDE reflected at 0 and 1 (`reflected_kde`; a deterministic function of the data).

The densities are precomputed here (about 150 grid points per violin) rather than left to
Vega-Lite's `transform_density`, so the drawing is exact and reproducible and the chart data stays
small.  `save_chart` writes offline HTML (Vega, Vega-Lite and vega-embed inlined), SVG or PNG.
"""

from __future__ import annotations

import base64
import re
from collections.abc import Sequence
from itertools import pairwise
from pathlib import Path
from typing import Any

import altair as alt
import numpy as np
import pandas as pd

from lbmstats.atomic import atomic_write_bytes
from lbmstats.results import Comparison, GroupResult, PolicySummary

GRID_POINTS = 150
# Quantiles of the posterior between which a violin is drawn: the omitted tails hold 2e-4 of mass.
TAIL = 1e-4
HALF_WIDTH = 0.42  # half the maximal violin width, in units of the policy spacing
MEAN_HALF_WIDTH = 0.30
SPIKE = 0.006  # half-height of the triangle that stands for a point mass
AGGREGATE_LABEL = "Aggregate"
METRIC_TITLES = {"success": "success rate", "task_completion": "task completion"}
VIEWS = ("posterior", "raw")
SAVE_SUFFIXES = (".html", ".svg", ".png")
Y_RANGES = ("full", "auto")
# Colour-blind friendly first (Okabe-Ito), then Tableau's 10; cycles beyond 17 policies.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442",
           "#4E79A7", "#F28E2B", "#E15759", "#76B7B2", "#59A14F", "#EDC948", "#B07AA1",
           "#FF9DA7", "#9C755F", "#BAB0AC")
_Y_TOP = 1.13  # y-scale top: room for the letters above violins that reach 1


# ---------------------------------------------------------------------------------------------
# densities
# ---------------------------------------------------------------------------------------------


def reflected_kde(values: Any, grid: Any, bandwidth: float | None = None,
                  min_bandwidth: float = 0.02) -> np.ndarray:
    """Gaussian kernel density of values in [0, 1], reflected at 0 and 1, evaluated at `grid`.

    f(x) = (1/n) sum_i [phi_h(x - v_i) + phi_h(x + v_i) + phi_h(2 - x - v_i)] for x in [0, 1], 0
    outside: the reflections return the mass a plain KDE would leak past the bounds, so f
    integrates to 1 over [0, 1] up to the (negligible) second reflections.  The bandwidth h
    defaults to Scott's rule, sd * n^(-1/5), floored at `min_bandwidth` so that constant or
    nearly constant data (common for task completion) still gives a finite, visible bump.
    Evaluated by `lbmstats.posteriors.reflected_gaussian_kde`.

    Parameters
    ----------
    values : array_like of float
        The observations (flattened), each in [0, 1].
    grid : array_like of float
        Where the density is evaluated.
    bandwidth : float or None, default None
        The kernel's standard deviation h; None: Scott's rule floored at `min_bandwidth`.
    min_bandwidth : float, default 0.02
        The floor of the default bandwidth (ignored when `bandwidth` is given).

    Returns
    -------
    numpy.ndarray
        The density at each grid point (0 outside [0, 1]); a deterministic function of the data,
        no sampling.

    Raises
    ------
    ValueError
        No values, a value outside [0, 1] or not finite, or a bandwidth that is not a positive
        finite number.
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        raise ValueError("reflected_kde needs at least one value")
    if not np.all(np.isfinite(v)) or v.min() < 0.0 or v.max() > 1.0:
        raise ValueError("reflected_kde: values must lie in [0, 1]")
    if bandwidth is None:
        sd = float(v.std(ddof=1)) if v.size > 1 else 0.0
        bandwidth = max(sd * v.size ** -0.2, min_bandwidth)
    h = float(bandwidth)
    if not (np.isfinite(h) and h > 0.0):
        raise ValueError(f"reflected_kde: bandwidth must be positive, got {bandwidth!r}")
    from lbmstats.posteriors import reflected_gaussian_kde  # the one reflected KDE

    return reflected_gaussian_kde(v, h, grid, 0.0, 1.0)


def _posterior_of(summary: PolicySummary, metric: str) -> Any:
    if summary.posterior is not None:
        return summary.posterior
    if metric == "success":
        # lazy: only summaries built by hand lack their posterior
        from lbmstats.posteriors import BetaPosterior

        return BetaPosterior.from_outcomes(summary.values)
    raise ValueError(f"policy {summary.policy!r} has no posterior to plot (task completion needs "
                     "a DirichletMeanPosterior in PolicySummary.posterior)")


def _posterior_range(post: Any) -> tuple[float, float]:
    """The y-range over which a posterior violin is drawn."""
    if hasattr(post, "ppf"):  # analytic (Beta): central 1 - 2*TAIL of the mass
        lo, hi = (float(q) for q in post.ppf([TAIL, 1.0 - TAIL]))
    else:  # sampled (Dirichlet mean): the range of the draws, padded by a tenth
        d = np.asarray(post.draws, dtype=float)
        lo, hi = float(d.min()), float(d.max())
        pad = 0.1 * (hi - lo)
        lo, hi = lo - pad, hi + pad
    return max(lo, 0.0), min(hi, 1.0)


def violin_profile(summary: PolicySummary, metric: str, view: str,
                   points: int = GRID_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(grid, density) of one violin: the curve whose mirrored area is drawn.

    view="raw" spans the observed range of the values (as seaborn's cut=0), so no violin
    suggests outcomes that never happened; view="posterior" spans the posterior (see
    `_posterior_range`).  The density is unnormalised for drawing (the chart scales each violin
    to the same maximal width).  A point mass (constant raw values, degenerate posterior) is
    drawn as a narrow triangle of half-height SPIKE around the point.

    Parameters
    ----------
    summary : PolicySummary
        The policy in one group; its ``posterior`` (or, for success, its ``values``) is drawn.
    metric : str
        "success" or "task_completion"; for success without a stored posterior the Beta posterior
        (uniform prior) is rebuilt from the outcomes.
    view : str
        "raw" for the per-rollout values (:func:`reflected_kde`); any other value draws the
        posterior.
    points : int, default GRID_POINTS
        Grid points of the curve.

    Returns
    -------
    grid : numpy.ndarray
        The y values (outcome scale, within [0, 1]).
    density : numpy.ndarray
        The unnormalised density at each grid point.

    Raises
    ------
    ValueError
        A task-completion summary without a posterior, for the posterior view; or, for the raw
        view, values outside [0, 1] (from :func:`reflected_kde`).
    """
    if view == "raw":
        vals = np.asarray(summary.values, dtype=float)
        lo, hi = float(vals.min()), float(vals.max())
        if hi > lo:
            grid = np.linspace(lo, hi, points)
            return grid, reflected_kde(vals, grid)
        return _spike(lo, points)
    post = _posterior_of(summary, metric)
    lo, hi = _posterior_range(post)
    if hi > lo:
        grid = np.linspace(lo, hi, points)
        dens = np.asarray(post.density(grid), dtype=float)
        if np.all(np.isfinite(dens)) and dens.max() > 0.0:
            return grid, dens
    return _spike(float(np.mean(np.asarray(getattr(post, "draws", [lo]), dtype=float))), points)


def _spike(centre: float, points: int) -> tuple[np.ndarray, np.ndarray]:
    grid = np.linspace(max(centre - SPIKE, 0.0), min(centre + SPIKE, 1.0), points)
    return grid, np.maximum(1.0 - np.abs(grid - centre) / SPIKE, 0.0) + 1e-12


# ---------------------------------------------------------------------------------------------
# chart data
# ---------------------------------------------------------------------------------------------


def policy_order(comparison: Comparison) -> list[str]:
    """All policies of a comparison in order of first appearance (defines positions and colours).

    Parameters
    ----------
    comparison : Comparison
        The results whose policies are listed (every metric and group).

    Returns
    -------
    list of str
        Each policy once, in order of first appearance over the results.
    """
    seen: dict[str, None] = {}
    for r in comparison.results:
        for p in r.policies:
            seen.setdefault(p.policy, None)
    return list(seen)


def policy_colors(policies: Sequence[str]) -> dict[str, str]:
    """The fixed policy -> colour mapping used by every chart (palette cycles past 17 policies).

    Parameters
    ----------
    policies : sequence of str
        The policies in their fixed order (:func:`policy_order`).

    Returns
    -------
    dict of str to str
        Policy -> hex colour of ``PALETTE``, by position in `policies`.
    """
    return {p: PALETTE[i % len(PALETTE)] for i, p in enumerate(policies)}


def _outer(group: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    return tuple((k, v) for k, v in group.items() if k != "task")


def _split_words(name: str) -> list[str]:
    """Pieces of a task name that may end a line: CamelCase words, or text up to a space,
    underscore or hyphen (kept, so "".join(pieces) == name)."""
    cuts = [m.start() for m in re.finditer(r"(?<=[a-z\d])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])"
                                            r"|(?<=[\s_-])(?=[^\s_-])", name)]
    bounds = [0, *cuts, len(name)]
    return [name[a:b] for a, b in pairwise(bounds) if b > a]


def wrap_label(name: str, width: int = 20) -> str:
    """Break a task name at word boundaries into the fewest lines of about `width` characters.

    Lines are balanced in length ("PutKiwiIn / CenterOfTable" rather than
    "PutKiwiInCenterOf / Table"). Words are CamelCase words or text up to a space, underscore or
    hyphen; a single word longer than `width` is not split.

    Parameters
    ----------
    name : str
        The task name (converted with ``str``).
    width : int, default 20
        The target line length in characters.

    Returns
    -------
    str
        The name with newlines inserted (trailing spaces of each line removed).
    """
    name = str(name)
    words = _split_words(name)
    if not words:
        return str(name)

    def greedy(limit: int) -> list[str]:
        lines: list[str] = []
        cur = ""
        for w in words:
            if cur and len(cur) + len(w) > limit:
                lines.append(cur)
                cur = w
            else:
                cur += w
        return lines + [cur]

    plain = greedy(width)
    total = sum(len(w) for w in words)
    target = -(-total // len(plain))  # ceil: the balanced line length for that many lines
    for limit in range(target, width + 1):
        lines = greedy(limit)
        if len(lines) <= len(plain):
            return "\n".join(line.rstrip() for line in lines)
    return "\n".join(line.rstrip() for line in plain)


def _panel_labels(results: list[GroupResult]) -> dict[int, str]:
    tasks = [r.group.get("task") for r in results if not r.is_aggregate]
    agg = AGGREGATE_LABEL if AGGREGATE_LABEL not in tasks else f"{AGGREGATE_LABEL} (all tasks)"
    labels: dict[int, str] = {}
    used: set[str] = set()
    for i, r in enumerate(results):
        label = agg if r.is_aggregate else wrap_label(str(r.group.get("task")))
        while label in used:  # two tasks that wrap to the same text stay distinct cells
            label += " "
        used.add(label)
        labels[i] = label
    return labels


def chart_data(results: list[GroupResult], metric: str, view: str,
               order: Sequence[str]) -> tuple[list[dict[str, Any]], list[str]]:
    """Records behind one figure, plus the panel order (aggregate first).

    One 'violin' record per violin holds its curve as arrays (y, x_lo, x_hi; rounded to 1e-6),
    which the chart flattens (Vega-Lite `flatten` transform): ~100 small records instead of
    thousands of points keeps the spec compact and quick to validate.  One 'summary' record per
    violin holds the mean tick, the letters and the tooltip fields.

    Parameters
    ----------
    results : list of GroupResult
        The groups of one figure (one metric, one outer group); each becomes a panel.
    metric : str
        "success" or "task_completion".
    view : str
        "posterior" or "raw" (see :func:`violin_profile`).
    order : sequence of str
        The fixed policy order; a policy's x position is its index here.

    Returns
    -------
    records : list of dict
        The 'violin' and 'summary' records (policies without ok rollouts are left out). A summary
        record's ``y`` is the empirical mean, ``ci_lo``/``ci_hi`` the policy's credible interval.
    panels : list of str
        The panel labels, aggregate first (wrapped task names, kept distinct).

    Raises
    ------
    KeyError
        A policy of `results` is not in `order`.
    ValueError
        As :func:`violin_profile`.
    """
    results = sorted(results, key=lambda r: not r.is_aggregate)  # stable: aggregate first
    labels = _panel_labels(results)
    pos = {p: i for i, p in enumerate(order)}
    rows: list[dict[str, Any]] = []
    for i, r in enumerate(results):
        panel = labels[i]
        for s in r.policies:
            if s.n == 0 or np.asarray(s.values).size == 0:
                continue  # no ok rollouts in this group: nothing to draw (compare reports it)
            grid, dens = violin_profile(s, metric, view)
            width = HALF_WIDTH * dens / dens.max()
            x = pos[s.policy]
            rows.append({"layer": "violin", "panel": panel, "policy": s.policy,
                         "y": _rl(grid), "x_lo": _rl(x - width), "x_hi": _rl(x + width)})
            top = float(grid.max())  # where the drawn violin ends
            vals = np.asarray(s.values, dtype=float)
            emp = float(vals.mean()) if vals.size else float(s.mean)
            rows.append({"layer": "summary", "panel": panel, "policy": s.policy,
                         "x": float(x), "x_lo": x - MEAN_HALF_WIDTH, "x_hi": x + MEAN_HALF_WIDTH,
                         "y": _r(emp), "letter_y": _r(min(top, 1.0) + 0.02), "letters": s.letters,
                         "n": int(s.n), "mean": float(s.mean),
                         "ci_lo": float(s.interval[0]), "ci_hi": float(s.interval[1])})
    return rows, [labels[i] for i in range(len(results))]


def _r(v: float) -> float:
    return round(float(v), 6)


def _rl(v: np.ndarray) -> list[float]:
    out: list[float] = np.round(np.asarray(v, dtype=float), 6).tolist()
    return out


# ---------------------------------------------------------------------------------------------
# charts
# ---------------------------------------------------------------------------------------------


def _outer_rank(outer: tuple[tuple[str, Any], ...]) -> tuple[int, ...]:
    """Sort key of an outer group: a nominal condition before any other (stable otherwise)."""
    return tuple(0 if str(v).lower() == "nominal" else 1 for k, v in outer if k == "condition")


def _describe(outer: tuple[tuple[str, Any], ...]) -> str:
    """'real, nominal'; non-text values carry their column name ('data_fraction=0.5')."""
    parts = [str(v) if isinstance(v, str) else f"{k}={v}" for k, v in outer]
    return ", ".join(parts) if parts else "all rollouts"


def _y_domain(data: list[dict[str, Any]], y_range: str) -> tuple[float, float, list[float]]:
    """(low, high, tick values) of the y scale.  "full": 0 to 1 (plus room for letters).  "auto":
    zoomed to the drawn violins, padded by a tenth, so slivers near 0 or 1 become readable."""
    if y_range == "full":
        return 0.0, _Y_TOP, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    ys = [y for row in data if row["layer"] == "violin" for y in row["y"]]
    ys += [row["letter_y"] for row in data if row["layer"] == "summary"]
    if not ys:
        return 0.0, _Y_TOP, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    lo, hi = min(ys), max(ys)
    pad = max(0.1 * (hi - lo), 0.01)
    lo, hi = max(lo - pad, 0.0), min(hi + 2 * pad, _Y_TOP)
    step = next((st for st in (0.01, 0.02, 0.025, 0.05, 0.1, 0.2) if (hi - lo) / st <= 6), 0.2)
    first = np.ceil(lo / step - 1e-9) * step
    ticks = [float(t) for t in np.round(np.arange(first, min(hi, 1.0) + 1e-9, step), 3)]
    return lo, hi, ticks


def _figure(results: list[GroupResult], metric: str, view: str, order: list[str],
            columns: int, alpha: float, title: str, subtitle: list[str] | None = None,
            y_range: str = "full") -> alt.FacetChart:
    data, panels = chart_data(results, metric, view, order)
    colors = policy_colors(order)
    k = len(order)
    y_title = METRIC_TITLES[metric]
    if metric == "task_completion" and view == "posterior":
        y_title = "mean task completion"
    x_scale = alt.Scale(domain=[-0.6, k - 0.4], nice=False, zero=False)
    y_lo, y_hi, y_ticks = _y_domain(data, y_range)
    if y_range == "auto":
        y_title += " (zoomed)"
    y_scale = alt.Scale(domain=[y_lo, y_hi], nice=False, zero=False)
    # The scale runs to _Y_TOP to leave room for letters; ticks, grid and labels stop at 1.
    # Vega thins explicit values down to tickCount (default height/40), hence tickCount=6.
    y_axis = alt.Axis(values=y_ticks, tickCount=6, format=".1f" if y_range == "full" else ".3~f",
                      title=y_title,
                      titleFontSize=12, labelFontSize=11, labelOverlap=False, grid=True,
                      gridColor="#dddddd", domain=False, ticks=False)
    color = alt.Color("policy:N", title=None,
                      scale=alt.Scale(domain=list(order), range=[colors[p] for p in order]),
                      # labelLimit=0: never truncate, two long names must not read the same (Fig. 7)
                      legend=alt.Legend(orient="top", symbolType="square", labelFontSize=12,
                                        labelLimit=0,
                                        symbolSize=150, columns=min(k, 6)))
    base = alt.Chart()
    violin = base.mark_area(orient="horizontal", opacity=0.85, stroke="#333333",
                            strokeWidth=0.6, interpolate="linear").encode(
        y=alt.Y("y:Q", scale=y_scale, axis=y_axis),
        x=alt.X("x_lo:Q", scale=x_scale, axis=None),
        x2="x_hi:Q",
        color=color,
        detail="policy:N",
    ).transform_filter(alt.datum.layer == "violin").transform_flatten(["y", "x_lo", "x_hi"])
    summary = base.transform_filter(alt.datum.layer == "summary")
    tooltip = [alt.Tooltip("policy:N"), alt.Tooltip("n:Q"),
               alt.Tooltip("y:Q", title="empirical mean", format=".3f"),
               alt.Tooltip("ci_lo:Q", title="interval low", format=".3f"),
               alt.Tooltip("ci_hi:Q", title="interval high", format=".3f"),
               alt.Tooltip("letters:N")]
    mean_tick = summary.mark_rule(color="black", strokeWidth=2).encode(
        y=alt.Y("y:Q", scale=y_scale), x=alt.X("x_lo:Q", scale=x_scale), x2="x_hi:Q",
        tooltip=tooltip)
    letters = summary.mark_text(baseline="bottom", fontSize=13, fontWeight="bold",
                                color="black").encode(
        x=alt.X("x:Q", scale=x_scale), y=alt.Y("letter_y:Q", scale=y_scale), text="letters:N")
    cell = alt.layer(violin, mean_tick, letters).properties(
        width=max(46 * k, 90), height=200, view=alt.ViewBackground(stroke=None))
    return alt.layer(cell, data=pd.DataFrame(data)).facet(
        facet=alt.Facet("panel:N", sort=panels, title=None,
                        header=alt.Header(labelExpr="split(datum.label, '\\n')", labelFontSize=11,
                                          labelFontWeight="bold", labelLimit=0)),
        columns=columns,
    ).properties(title=alt.TitleParams(title, subtitle=subtitle or _subtitle(metric, view, alpha),
                                       anchor="start", fontSize=14))


def _subtitle(metric: str, view: str, alpha: float, comparison: Comparison | None = None) -> list[str]:
    """What the figure assumes: its test's null and mode, the family, the intervals, the letters."""
    lines = []
    if comparison is not None:
        from lbmstats.results import assumptions

        a = assumptions(comparison)
        stated = a.get(metric, {})
        if stated.get("test") == "lai":
            err = stated.get("worst_case_error_max")
            lines.append(f"Lai sequential paired test, null '{stated['null']}' (equal success probability on "
                         f"every initial condition{', rollouts of a pair independent' if stated['null'] == 'independent' else ', any dependence within a pair'}), "
                         f"{stated['mode']}" + (f"; largest exact per-pair error {err:.4g}" if err is not None else ""))
        elif stated:
            lines.append(f"test: {stated['null']}")
        lines.append(f"family-wise alpha {alpha:g} over the pairs of each cell; {a['correction_meaning']}")
        iv = a["intervals"]
        if view == "posterior":
            lines.append(f"violins: posterior ({iv['posterior'].get(metric, '')}); "
                         f"{iv['level']:.0%} intervals are posterior credible intervals")
        flagged = [r for r in comparison.flagged_groups if r.metric == metric]
        if flagged and stated.get("null") == "independent":
            lines.append(f"warning: the data of {len(flagged)} cell(s) contradict the independent null; "
                         "use --null discordant")
    lines.append(f"letters: policies sharing a letter were not shown different (global alpha = {alpha:g}), "
                 "which does not make them equivalent; tick: empirical mean")
    prior = None if comparison is None else comparison.settings.get("tc_prior", 1.0)
    if metric == "task_completion" and view == "posterior" and prior in (1, 1.0, "uniform"):
        lines.append("the uniform Dirichlet prior over the k/M support pulls the posterior of the "
                     "mean towards the middle of the support")
    return lines


def violin_chart(comparison: Comparison, metric: str = "success", view: str = "posterior",
                 group: dict[str, Any] | None = None, columns: int = 4, *,
                 policies: Sequence[str] | None = None,
                 y_range: str = "full") -> alt.FacetChart | alt.VConcatChart:
    """Violin figure(s) of one metric of a comparison.

    Outer groups come in a natural order: the nominal condition first, then the rest as the
    comparison has them.

    Parameters
    ----------
    comparison : Comparison
        The results to draw; the subtitle states its assumptions (test, null, mode, family-wise
        alpha and correction, interval kind, the meaning of the letters).
    metric : str, default "success"
        "success" or "task_completion"; must be in the comparison.
    view : str, default "posterior"
        "posterior" (Beta posterior of the success rate, Dirichlet posterior of the mean task
        completion) or "raw" (task completion only: the distribution of per-rollout values).
    group : dict or None, default None
        The outer group to draw (e.g. {"domain": "real", "condition": "nominal"}); keys are
        the comparison's grouping columns other than "task" and all must match.  None draws every
        outer group: one figure if there is one, else a vertical stack of one figure per outer
        group (each with its own tasks; row facets would force the same tasks on every row).
    columns : int, default 4
        Facet cells per row, at least 1.
    policies : sequence of str or None, default None
        The fixed order (and colours) of the policies, default their order of first appearance
        in the comparison; must list every policy of the metric's results, each once.
    y_range : str, default "full"
        "full" (0 to 1, the default) or "auto" (each figure zoomed to its violins, so
        slivers near 0 or 1 can be read; the axis title says "zoomed").

    Returns
    -------
    altair.FacetChart or altair.VConcatChart
        One faceted figure, or a vertical stack of them (one per outer group, colours shared).

    Raises
    ------
    ValueError
        The metric is not in the comparison, an unknown view or y_range, view "raw" for success,
        `columns` not a positive integer, duplicate or missing names in `policies`, a `group`
        with a "task" key or that matches no results, or (from :func:`violin_profile`) a
        task-completion summary without a posterior.
    """
    metrics = sorted({r.metric for r in comparison.results})
    if metric not in metrics:
        raise ValueError(f"metric {metric!r} is not in this comparison (available: "
                         f"{', '.join(metrics) or 'none'})")
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
    if view == "raw" and metric != "task_completion":
        raise ValueError("view='raw' shows per-rollout task completion values; for success use "
                         "view='posterior'")
    if y_range not in Y_RANGES:
        raise ValueError(f"y_range must be one of {', '.join(Y_RANGES)}, got {y_range!r}")
    if not isinstance(columns, int) or isinstance(columns, bool) or columns < 1:
        raise ValueError(f"columns must be a positive integer, got {columns!r}")
    order = list(policies) if policies is not None else policy_order(comparison)
    if len(set(order)) != len(order):
        raise ValueError("policies: duplicate policy names")
    results = [r for r in comparison.results if r.metric == metric]
    missing = sorted({p.policy for r in results for p in r.policies} - set(order))
    if missing:
        raise ValueError(f"policies: order lacks {', '.join(missing)}")
    if group is not None:
        if "task" in group:
            raise ValueError("group selects an outer group; leave out 'task' (every task is a cell)")
        results = [r for r in results if all(r.group.get(k) == v for k, v in group.items())]
        if not results:
            avail = sorted({_describe(_outer(r.group)) for r in comparison.results
                            if r.metric == metric})
            raise ValueError(f"no {metric} results for group {group!r} (available: "
                             f"{'; '.join(avail)})")
    by_outer: dict[tuple[tuple[str, Any], ...], list[GroupResult]] = {}
    for r in results:
        by_outer.setdefault(_outer(r.group), []).append(r)
    what = {"success": "Beta posterior of the success rate",
            "task_completion": ("Dirichlet posterior of the mean task completion" if view == "posterior"
                                else "distribution of per-rollout task completion")}[metric]
    subtitle = _subtitle(metric, view, comparison.alpha, comparison)
    figures = [_figure(rs, metric, view, order, columns, comparison.alpha,
                       f"{METRIC_TITLES[metric]}: {_describe(outer)} ({what})", subtitle, y_range)
               for outer, rs in sorted(by_outer.items(), key=lambda kv: _outer_rank(kv[0]))]
    if len(figures) == 1:
        return figures[0]
    stacked: alt.VConcatChart = alt.vconcat(*figures, spacing=30).resolve_scale(color="shared")
    return stacked


# ---------------------------------------------------------------------------------------------
# saving
# ---------------------------------------------------------------------------------------------


def _vl_version() -> str:
    """The Vega-Lite version altair writes, as vl-convert names it (e.g. '6.4')."""
    major, minor = alt.SCHEMA_VERSION.lstrip("v").split(".")[:2]
    return f"{major}.{minor}"


def _spec(chart: Any) -> dict[str, Any]:
    if isinstance(chart, dict):
        return chart
    if hasattr(chart, "to_dict"):
        spec: dict[str, Any] = chart.to_dict()
        return spec
    raise TypeError(f"save_chart needs an Altair chart or a Vega-Lite dict, got {type(chart).__name__}")


# What must not appear raw in JSON embedded in an HTML <script>: "<" ("</script>", "<!--"),
# ">" and "&" (for good measure), and U+2028/U+2029 (line terminators in older JavaScript).
# Inside JSON strings these \u escapes mean the same characters; outside strings they never occur.
_SCRIPT_UNSAFE = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028",
                  "\u2029": "\\u2029"}
_SPEC_LINE = "\n    const spec = "


def script_safe_json(obj: Any) -> str:
    """JSON text of `obj` that is safe inside an HTML <script> element (see _SCRIPT_UNSAFE).

    Parameters
    ----------
    obj : object
        Anything ``json.dumps`` accepts, without NaN or infinities.

    Returns
    -------
    str
        Compact JSON with ``<``, ``>``, ``&``, U+2028 and U+2029 written as ``\\u`` escapes; it
        decodes to the same value.

    Raises
    ------
    ValueError
        `obj` holds NaN or an infinity (``allow_nan=False``).
    TypeError
        `obj` holds a value JSON cannot encode.
    """
    import json

    text = json.dumps(obj, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    return "".join(_SCRIPT_UNSAFE.get(c, c) for c in text)


def _embed_spec_safely(html: str, spec: dict[str, Any]) -> str:
    """Replace the spec that vl-convert's HTML template embeds raw (a policy name holding
    "</script><script>..." would end the script and run its own) by `script_safe_json(spec)`.

    The template's spec line is "    const spec = {json};": serialised JSON holds no raw newline,
    so the last line starting that way is the template's. The JSON found there must decode to
    `spec`, else the template changed and we refuse rather than write an unsafe file."""
    import json

    start = html.rfind(_SPEC_LINE)
    if start < 0:
        raise RuntimeError("vl-convert's HTML template changed: cannot find the embedded spec")
    begin = start + len(_SPEC_LINE)
    end = html.find("\n", begin)
    body = html[begin:end].rstrip()
    if not body.endswith(";") or json.loads(body[:-1]) != json.loads(json.dumps(spec)):
        raise RuntimeError("vl-convert's HTML template changed: the embedded spec is not where expected")
    return html[:begin] + script_safe_json(spec) + ";" + html[end:]


def _render(spec: dict[str, Any], suffix: str) -> bytes:
    import vl_convert as vlc

    version = _vl_version()
    if suffix == ".html":
        html = vlc.vegalite_to_html(spec, vl_version=version, bundle=True)
        return _embed_spec_safely(html, spec).encode("utf-8")
    if suffix == ".svg":
        return vlc.vegalite_to_svg(spec, vl_version=version).encode("utf-8")
    return vlc.vegalite_to_png(spec, vl_version=version, scale=2.0)


def mimebundle(chart: Any, png_scale: float = 1.5) -> dict[str, Any]:
    """A Jupyter display bundle of a chart: the Vega-Lite spec (interactive where the front end
    renders Vega-Lite, e.g. JupyterLab) plus a PNG fallback for static viewers (nbconvert,
    GitHub).  Show it with `IPython.display.display(mimebundle(chart), raw=True)`.

    The spec goes under the standard `application/vnd.vegalite.vN+json` type (altair's own
    renderer uses a `.json` suffix that nbformat rejects when a notebook is saved).

    Parameters
    ----------
    chart : altair chart or dict
        The chart, or its Vega-Lite spec.
    png_scale : float, default 1.5
        Scale factor of the PNG fallback.

    Returns
    -------
    dict
        MIME type -> content: the Vega-Lite spec, the base64 PNG and a text/plain line.

    Raises
    ------
    TypeError
        `chart` is neither an Altair chart nor a dict.
    """
    import vl_convert as vlc

    spec = _spec(chart)
    png = vlc.vegalite_to_png(spec, vl_version=_vl_version(), scale=png_scale)
    major = _vl_version().split(".")[0]
    return {f"application/vnd.vegalite.v{major}+json": spec,
            "image/png": base64.b64encode(png).decode("ascii"),
            "text/plain": f"<{type(chart).__name__}: violin chart>"}


def save_chart(chart: Any, path: str | Path) -> Path:
    """Write a chart to .html (self-contained: the Vega, Vega-Lite and vega-embed JavaScript is
    inlined, so it renders offline), .svg or .png (2x scale), atomically (temp file + os.replace).

    Returns the path written.  An unknown suffix raises ValueError naming the supported ones.

    Parameters
    ----------
    chart : altair chart or dict
        The chart, or its Vega-Lite spec.
    path : str or pathlib.Path
        The output file; its suffix (case-insensitive) picks the format.

    Returns
    -------
    pathlib.Path
        `path` as given.

    Raises
    ------
    ValueError
        The suffix is not .html, .svg or .png (nothing is written).
    TypeError
        `chart` is neither an Altair chart nor a dict.
    OutputError
        `path` cannot be written; the old file is kept.
    """
    p = Path(path)
    if p.suffix.lower() not in SAVE_SUFFIXES:
        raise ValueError(f"cannot save a chart as {p.name!r}: supported suffixes are "
                         f"{', '.join(SAVE_SUFFIXES)}")
    atomic_write_bytes(p, chart_bytes(chart, p.suffix), what="chart")
    return p


def chart_bytes(chart: Any, suffix: str) -> bytes:
    """The file content `save_chart` writes for `suffix` (.html, .svg or .png).

    HTML embeds the spec with `script_safe_json`, so names in the data (policies, tasks,
    conditions) are data to the page, never markup or script; SVG text is escaped by Vega.

    Parameters
    ----------
    chart : altair chart or dict
        The chart, or its Vega-Lite spec.
    suffix : str
        ".html", ".svg" or ".png" (case-insensitive).

    Returns
    -------
    bytes
        The file content: self-contained HTML, SVG text (both UTF-8) or PNG at 2x scale.

    Raises
    ------
    ValueError
        An unsupported suffix.
    TypeError
        `chart` is neither an Altair chart nor a dict.
    RuntimeError
        vl-convert's HTML template changed so that the spec cannot be embedded safely.
    """
    suffix = suffix.lower()
    if suffix not in SAVE_SUFFIXES:
        raise ValueError(f"cannot save a chart as {suffix!r}: supported suffixes are "
                         f"{', '.join(SAVE_SUFFIXES)}")
    return _render(_spec(chart), suffix)
