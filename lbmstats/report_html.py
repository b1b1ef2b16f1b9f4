"""A self-contained, offline HTML report of a comparison (`lbmstats report`).

One page a researcher can share: the settings the comparison ran with (every key of
`Comparison.settings`, so settings added later show up without a change here), a summary table
of the Compact Letter Display letters, the violins of each outer group (`lbmstats.plots`), a
data-scaling view (x = data fraction) where the grouping has a ``data_fraction`` column, the
pairwise verdicts, and a generated "Methods" paragraph with its references.

Offline: the Vega, Vega-Lite and vega-embed JavaScript (vl-convert's bundle) is inlined once, each
chart spec is embedded as JSON, and a Content-Security-Policy forbids every network fetch
(``default-src 'none'``), so the page makes no request and a stray one would show as a console
error.  Escaping: every text goes through `html.escape`; every JSON embedded in a ``<script>``
goes through `script_json`, which writes ``<``, ``>``, ``&``, U+2028 and U+2029 as ``\\u``
escapes (valid JSON, and no ``</script>`` or ``<!--`` can end or change the script element).
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lbmstats.results import Comparison, GroupResult
from lbmstats.vocabulary import A_BETTER, B_BETTER

FIGURE_FORMATS = ("pdf", "png", "svg")
FRACTION = "data_fraction"

REFERENCES = {
    "lai": ("Lai, T. L. (1988). Nearly optimal sequential tests of composite hypotheses. "
            "The Annals of Statistics, 16(2), 856-886."),
    "lbm": ("TRI LBM Team (2025). A careful examination of large behavior models for multitask "
            "dexterous manipulation. arXiv:2507.05331."),
    "welch": ("Welch, B. L. (1947). The generalization of 'Student's' problem when several "
              "different population variances are involved. Biometrika, 34(1-2), 28-35."),
    "barnard": "Barnard, G. A. (1945). A new test for 2x2 tables. Nature, 156, 177.",
    "mcnemar": ("McNemar, Q. (1947). Note on the sampling error of the difference between "
                "correlated proportions or percentages. Psychometrika, 12(2), 153-157."),
    "bonferroni": ("Dunn, O. J. (1961). Multiple comparisons among means. Journal of the American "
                   "Statistical Association, 56(293), 52-64."),
    "holm": ("Holm, S. (1979). A simple sequentially rejective multiple test procedure. "
             "Scandinavian Journal of Statistics, 6(2), 65-70."),
    "piepho": ("Piepho, H.-P. (2004). An algorithm for a letter-based representation of "
               "all-pairwise comparisons. Journal of Computational and Graphical Statistics, "
               "13(2), 456-466."),
}

SETTING_LABELS = {
    "alpha": "global alpha (family-wise error rate per group)",
    "test": "success test",
    "null": "Lai null hypothesis",
    "mode": "Lai calibration mode",
    "correction": "multiplicity correction",
    "interval_level": "credible level of the intervals",
    "seed": "seed of the posterior draws",
    "group_by": "outer grouping columns (task is innermost)",
}


# ---------------------------------------------------------------------------------------------
# escaping
# ---------------------------------------------------------------------------------------------

_SCRIPT_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026",
                   "\u2028": "\\u2028", "\u2029": "\\u2029"}


def script_json(obj: Any) -> str:
    """JSON text safe to place inside an HTML ``<script>`` element.

    ``<``, ``>``, ``&``, U+2028 and U+2029 become ``\\u`` escapes.  Outside strings JSON has none
    of these characters, so the replacement only touches string contents, where a ``\\u``
    escape decodes to the same character: ``json.loads(script_json(x)) == json.loads(json.dumps(x))``.

    Parameters
    ----------
    obj : Any
        A JSON-able value.

    Returns
    -------
    str
        The JSON text.

    Raises
    ------
    ValueError
        NaN or infinities (they are not JSON).
    """
    text = json.dumps(obj, allow_nan=False, ensure_ascii=False)
    return "".join(_SCRIPT_ESCAPES.get(ch, ch) for ch in text)


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _inline_script(js: str) -> str:
    """JavaScript placed in a ``<script>`` element: a literal ``</script`` would end it early."""
    return js.replace("</script", "<\\/script").replace("</SCRIPT", "<\\/SCRIPT")


# ---------------------------------------------------------------------------------------------
# text parts
# ---------------------------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_fmt(v) for v in value) if value else "(none)"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True, default=str)
    if value is None:
        return "(not set)"
    return str(value)


def settings_rows(comparison: Comparison) -> list[tuple[str, str, str]]:
    """(key, description, value) of every setting: alpha, then `comparison.settings` in order.

    Unknown keys (settings added after this module) are listed under their own name.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.

    Returns
    -------
    list of (str, str, str)
        The rows of the report's settings table.
    """
    items = [("alpha", comparison.alpha), *comparison.settings.items()]
    return [(k, SETTING_LABELS.get(k, k.replace("_", " ")), _fmt(v)) for k, v in items]


def _group_text(group: dict[str, Any]) -> str:
    parts = []
    for k, v in group.items():
        if k == "task" and v == "*":
            parts.append("aggregate")
        elif isinstance(v, str):
            parts.append(v)
        else:
            parts.append(f"{k}={_fmt(v)}")
    return ", ".join(parts)


def _tests_used(comparison: Comparison) -> dict[str, set[str]]:
    used: dict[str, set[str]] = {}
    for r in comparison.results:
        for p in r.pairs:
            used.setdefault(r.metric, set()).add(p.test)
    return used


def methods_paragraph(comparison: Comparison) -> tuple[str, list[str]]:
    """A "Methods" paragraph a paper can quote, and the references it cites (in citation order).

    Built from what the comparison records: its settings, the tests its pairs actually ran,
    the number of policies, groups and rollouts, and the per-pair level.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.

    Returns
    -------
    paragraph : str
        The text, citations as [1], [2], ...
    references : list of str
        The cited references, in citation order.
    """
    s = comparison.settings
    cites: list[str] = []

    def cite(key: str) -> str:
        if key not in cites:
            cites.append(key)
        return f"[{cites.index(key) + 1}]"

    results = comparison.results
    policies = sorted({p.policy for r in results for p in r.policies})
    tasks = sorted({str(r.group.get("task")) for r in results if not r.is_aggregate})
    ns = [p.n for r in results if not r.is_aggregate for p in r.policies]
    used = _tests_used(comparison)
    level = s.get("interval_level", 0.95)
    out: list[str] = []
    out.append(f"We compared {len(policies)} policies on {len(tasks)} task"
               f"{'s' if len(tasks) != 1 else ''}"
               + (f" ({min(ns)} to {max(ns)} rollouts per policy and task)" if ns and min(ns) != max(ns)
                  else f" ({ns[0]} rollouts per policy and task)" if ns else "")
               + f", following the evaluation protocol of the LBM paper {cite('lbm')}.")
    by = s.get("group_by")
    if by:
        out.append(f"Every task was analysed separately within each combination of "
                   f"{', '.join(map(str, by))}; the aggregate pools the tasks of a combination.")
    succ = used.get("success", set())
    if "lai" in succ:
        null = s.get("null", "independent")
        null_text = ("equal success rates with independent outcomes within a pair (at its worst "
                     "case, p = 1/2)" if null == "independent" else
                     "equal success rates with any dependence within a pair (every pair "
                     "discordant, the worst case)")
        mode = s.get("mode", "strict")
        mode_text = ("the probability of any false declaration, in either direction"
                     if mode == "strict" else "the probability of a false declaration in each "
                     "direction separately")
        n_max = sorted({p.n_max for r in results for p in r.pairs if p.n_max is not None})
        budget = (f" with a budget of {n_max[0]} pairs" if len(n_max) == 1 else
                  f" with budgets of {n_max[0]} to {n_max[-1]} pairs" if n_max else "")
        out.append(f"Success rates of two policies were compared with Lai's sequential test of "
                   f"paired binary outcomes {cite('lai')}, calibrated exactly (by dynamic "
                   f"programming) under the null of {null_text}{budget}; the calibration bounds "
                   f"{mode_text}.")
    if "barnard" in succ:
        out.append(f"Success rates were compared with Barnard's exact unconditional test on the "
                   f"2x2 table of successes {cite('barnard')} (unpaired).")
    if "mcnemar" in succ:
        out.append(f"Success rates were compared with McNemar's exact test on the discordant "
                   f"pairs {cite('mcnemar')} (paired).")
    if "welch" in used.get("task_completion", set()):
        out.append(f"Mean task completion was compared with Welch's unequal-variance t-test "
                   f"{cite('welch')}.")
    correction = s.get("correction", "bonferroni")
    pair_counts = sorted({len(r.pairs) for r in results if r.pairs})
    alpha = comparison.alpha
    if correction == "holm":
        corr = (f"Within each group the family-wise error rate over all pairs was held at "
                f"alpha = {alpha:g} with Holm's step-down procedure {cite('holm')}")
    else:
        per = ", ".join(f"{alpha / m:.4g}" for m in pair_counts)
        corr = (f"Within each group the family-wise error rate over all pairs was held at "
                f"alpha = {alpha:g} with the Bonferroni correction {cite('bonferroni')}"
                + (f" (per-pair level {per})" if per else ""))
    out.append(corr + ".")
    out.append(f"Policies were summarised by Compact Letter Display letters {cite('piepho')}: two "
               f"policies that share a letter were not shown different; 'a' marks the best mean.")
    prior_tc = s.get("tc_prior")
    metrics = _metrics(comparison)
    parts = []
    if "success" in metrics:
        parts.append("for the success rate of the Beta posterior under a uniform Beta(1, 1) prior")
    if "task_completion" in metrics:
        parts.append("for the mean task completion of the Dirichlet posterior over the k/M support"
                     + (f" (prior: {_fmt(prior_tc)})" if prior_tc is not None else
                        " under a uniform Dirichlet prior")
                     + (f", from posterior draws with seed {s['seed']}" if "seed" in s else ""))
    out.append(f"Intervals are equal-tailed {level:.0%} credible intervals: {', '.join(parts)}.")
    known = {"alpha", "test", "null", "mode", "correction", "interval_level", "seed", "group_by",
             "tc_prior"}
    extra = [f"{k.replace('_', ' ')}: {_fmt(v)}" for k, v in s.items() if k not in known]
    if extra:
        out.append("Further settings: " + "; ".join(extra) + ".")
    return " ".join(out), [REFERENCES[k] for k in cites]


def derived_success_note(df: Any) -> str | None:
    """A note when the success column equals ``task_completion == 1`` on every rollout.

    Importers of task-completion data (e.g. the Dryad files of Figs. 4D-F and 6) define success
    as every milestone reached; a reader should know that such a success rate was derived, not
    published.

    Parameters
    ----------
    df : pandas.DataFrame or None
        The rollout table compared.

    Returns
    -------
    str or None
        The note; None when the table has no task completion or its success differs anywhere.
    """
    if df is None or "task_completion" not in df.columns or "success" not in df.columns:
        return None
    tc = df["task_completion"]
    ok = tc.notna()
    if not ok.any():
        return None
    if bool(((tc[ok] >= 1.0) == df.loc[ok, "success"].astype(bool)).all()):
        return ("success equals task_completion == 1 (every milestone reached) on every rollout: "
                "it may be derived from task completion rather than an outcome the source "
                "published (the Dryad importer derives it so for the task-completion files).")
    return None


# ---------------------------------------------------------------------------------------------
# charts
# ---------------------------------------------------------------------------------------------


def _metrics(comparison: Comparison) -> list[str]:
    order = ["success", "task_completion"]
    return sorted({r.metric for r in comparison.results}, key=order.index)


def has_fraction(comparison: Comparison) -> bool:
    """Whether the comparison is grouped by data fraction (the data-scaling view applies).

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.

    Returns
    -------
    bool
        True if some result's group has ``data_fraction``.
    """
    return any(FRACTION in r.group for r in comparison.results)


def scaling_chart(comparison: Comparison, metric: str) -> Any:
    """Data-scaling view: x = data fraction, y = the mean with its credible interval, one line
    per policy, one cell per (outer group, task), letters above each interval.

    Letters compare the policies *at one fraction* (each fraction is its own group).

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    metric : str
        "success" or "task_completion".

    Returns
    -------
    altair.Chart
        The chart.

    Raises
    ------
    ValueError
        No results of `metric` grouped by data fraction.
    """
    import altair as alt
    import pandas as pd

    from lbmstats.plots import METRIC_TITLES, policy_colors, policy_order

    order = policy_order(comparison)
    colors = policy_colors(order)
    rows = []
    for r in comparison.results:
        if r.metric != metric or FRACTION not in r.group:
            continue
        outer = {k: v for k, v in r.group.items() if k not in (FRACTION, "task")}
        task = "aggregate" if r.is_aggregate else str(r.group.get("task"))
        panel = ", ".join([*(str(v) for v in outer.values()), task])
        for p in r.policies:
            if p.n == 0:
                continue
            rows.append({"panel": panel, "fraction": float(r.group[FRACTION]), "policy": p.policy,
                         "mean": float(p.mean), "lo": float(p.interval[0]),
                         "hi": float(p.interval[1]), "letters": p.letters, "n": int(p.n)})
    if not rows:
        raise ValueError(f"no {metric} results grouped by {FRACTION}")
    data = pd.DataFrame(rows)
    panels = list(dict.fromkeys(data["panel"]))
    color = alt.Color("policy:N", title=None,
                      scale=alt.Scale(domain=order, range=[colors[p] for p in order]),
                      legend=alt.Legend(orient="top", labelLimit=0, labelFontSize=12))
    x = alt.X("fraction:Q", title="fraction of the finetuning data",
              axis=alt.Axis(format="~%", values=sorted(set(data["fraction"]))))
    y_title = METRIC_TITLES[metric] if metric == "success" else "mean task completion"
    y = alt.Y("mean:Q", title=y_title, scale=alt.Scale(domain=[0, 1.08], nice=False),
              axis=alt.Axis(values=[0, 0.2, 0.4, 0.6, 0.8, 1.0]))
    tooltip = ["policy:N", alt.Tooltip("fraction:Q", format="~%"), "n:Q",
               alt.Tooltip("mean:Q", format=".3f"), alt.Tooltip("lo:Q", format=".3f"),
               alt.Tooltip("hi:Q", format=".3f"), "letters:N"]
    base = alt.Chart()
    line = base.mark_line(point=True).encode(x=x, y=y, color=color, tooltip=tooltip)
    bars = base.mark_rule().encode(x=x, y="lo:Q", y2="hi:Q", color=color)
    text = base.mark_text(dy=-6, baseline="bottom", fontWeight="bold").encode(
        x=x, y="hi:Q", text="letters:N", color=color)
    return alt.layer(line, bars, text, data=data).properties(width=320, height=220).facet(
        facet=alt.Facet("panel:N", sort=panels, title=None), columns=3,
    ).properties(title=alt.TitleParams(
        f"{METRIC_TITLES[metric]} against the fraction of data",
        subtitle=[f"points: mean; bars: {comparison.settings.get('interval_level', 0.95):.0%} "
                  f"credible interval; letters compare the policies at one fraction "
                  f"(global alpha = {comparison.alpha:g})"], anchor="start"))


def report_charts(comparison: Comparison, y_range: str = "full") -> list[tuple[str, Any]]:
    """(title, chart) of every figure of the report: per metric, the scaling view where the
    grouping has a data fraction, else the violins (one figure per outer group).

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    y_range : str
        Violin y axis: "full" ([0, 1]) or "auto" (zoomed to the drawn violins).

    Returns
    -------
    list of (str, altair chart)
        The figures, titled "<metric>: data scaling" or "<metric>: violins".
    """
    from lbmstats.plots import violin_chart

    charts = []
    for metric in _metrics(comparison):
        if has_fraction(comparison):
            charts.append((f"{metric}: data scaling", scaling_chart(comparison, metric)))
        else:
            charts.append((f"{metric}: violins",
                           violin_chart(comparison, metric=metric, columns=5, y_range=y_range)))
    return charts


def save_figures(comparison: Comparison, stem: str | Path, fmt: str,
                 y_range: str = "full") -> list[Path]:
    """Write each report figure as STEM-METRIC.FMT through vl-convert, atomically.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    stem : str or Path
        Path stem of the files.
    fmt : str
        "pdf", "png" or "svg".
    y_range : str
        Violin y axis: "full" ([0, 1]) or "auto" (zoomed to the drawn violins).

    Returns
    -------
    list of Path
        The written files.

    Raises
    ------
    ValueError
        An unknown format.
    """
    import vl_convert as vlc

    from lbmstats.atomic import atomic_write_bytes
    from lbmstats.plots import _vl_version

    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    stem = Path(stem)
    written = []
    for title, chart in report_charts(comparison, y_range=y_range):
        spec = chart.to_dict()
        if fmt == "pdf":
            data = vlc.vegalite_to_pdf(spec, vl_version=_vl_version())
        elif fmt == "png":
            data = vlc.vegalite_to_png(spec, vl_version=_vl_version(), scale=2.0)
        else:
            data = vlc.vegalite_to_svg(spec, vl_version=_vl_version()).encode("utf-8")
        metric = title.split(":")[0]
        path = stem.with_name(f"{stem.name}-{metric}.{fmt}")
        atomic_write_bytes(path, data)
        written.append(path)
    return written


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2em auto;max-width:1200px;
color:#222;padding:0 1em;line-height:1.45}
h1{font-size:1.6em}h2{font-size:1.25em;border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f4f4f4}td.num{text-align:right;font-variant-numeric:tabular-nums}
td.letters{font-weight:bold;text-align:center}
.note{background:#fff8e1;border-left:4px solid #f0b400;padding:.5em .8em}
.chart{margin:1em 0;overflow-x:auto}#errors{color:#b00020;white-space:pre-wrap}
details{margin:.4em 0}summary{cursor:pointer}
"""

# Renders every spec; reports errors (script errors, failed renders, CSP violations, i.e. any
# attempted network request) into #errors, and marks the body when all charts have rendered.
_RUNNER = """
(function(){
  var errors = document.getElementById('errors');
  function fail(msg){ errors.textContent += msg + '\\n'; document.body.setAttribute('data-errors', '1'); }
  window.addEventListener('error', function(e){ fail('error: ' + e.message); });
  document.addEventListener('securitypolicyviolation', function(e){
    fail('blocked request: ' + e.blockedURI + ' (' + e.violatedDirective + ')'); });
  var nodes = document.querySelectorAll('script[type="application/json"][data-chart]');
  var done = 0, total = nodes.length;
  document.body.setAttribute('data-charts-total', String(total));
  nodes.forEach(function(node){
    var spec = JSON.parse(node.textContent);
    var target = document.getElementById(node.getAttribute('data-chart'));
    vegaEmbed(target, spec, {renderer: 'svg', actions: false}).then(function(){
      done += 1; target.setAttribute('data-rendered', '1');
      document.body.setAttribute('data-charts-rendered', String(done));
      if (done === total) {  // where each chart lies on the page, for screenshot checks
        var boxes = [];
        nodes.forEach(function(n){
          var svg = document.getElementById(n.getAttribute('data-chart')).querySelector('svg');
          var r = svg ? svg.getBoundingClientRect() : {x: 0, y: 0, width: 0, height: 0};
          boxes.push({x: r.x + window.scrollX, y: r.y + window.scrollY, width: r.width, height: r.height});
        });
        document.body.setAttribute('data-chart-boxes', JSON.stringify(boxes));
      }
    }).catch(function(err){ fail('chart ' + target.id + ': ' + err); });
  });
})();
"""


def _letters_table(comparison: Comparison) -> str:
    out = []
    for metric in _metrics(comparison):
        results = [r for r in comparison.results if r.metric == metric]
        policies = list(dict.fromkeys(p.policy for r in results for p in r.policies))
        head = "".join(f"<th>{_e(p)}</th>" for p in policies)
        out.append(f"<h3>{_e(metric.replace('_', ' '))}</h3><table class='letters-table'>"
                   f"<thead><tr><th>group</th>{head}</tr></thead><tbody>")
        for r in results:
            group_json = _e(json.dumps(r.group, sort_keys=True, default=str))
            cells = []
            by = {p.policy: p for p in r.policies}
            for name in policies:
                p = by.get(name)
                if p is None:
                    cells.append("<td></td>")
                    continue
                cells.append(f"<td class='letters' data-metric='{_e(metric)}' "
                             f"data-group='{group_json}' data-policy='{_e(name)}' "
                             f"title='{_e(f'n={p.n}, mean={p.mean:.3f}')}'>{_e(p.letters)}</td>")
            out.append(f"<tr><th>{_e(_group_text(r.group))}</th>{''.join(cells)}</tr>")
        out.append("</tbody></table>")
    return "\n".join(out)


def _verdict(p: Any) -> str:
    return {A_BETTER: f"{p.a} > {p.b}", B_BETTER: f"{p.b} > {p.a}"}.get(p.decision, f"{p.a} ~ {p.b}")


def _num(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return format(v, spec)


def _group_table(r: GroupResult, level: float) -> str:
    rows = "".join(
        f"<tr><td>{_e(p.policy)}</td><td class='num'>{p.n}</td>"
        f"<td class='num'>{'' if p.successes is None else p.successes}</td>"
        f"<td class='num'>{p.mean:.3f}</td>"
        f"<td class='num'>{p.interval[0]:.3f} to {p.interval[1]:.3f}</td>"
        f"<td class='letters'>{_e(p.letters)}</td>"
        f"<td class='num'>{p.excluded or ''}</td></tr>" for p in r.policies)
    pairs = "".join(
        f"<tr><td>{_e(_verdict(p))}</td><td>{_e(p.test)}</td><td class='num'>{p.alpha:.4g}</td>"
        f"<td class='num'>{p.n_pairs}</td><td class='num'>{'' if p.stopped_at is None else p.stopped_at}</td>"
        f"<td class='num'>{_num(p.p_value)}</td><td class='num'>{_num(p.p_adjusted)}</td>"
        f"<td class='num'>{p.unpaired or ''}</td></tr>" for p in r.pairs)
    return (f"<details><summary>{_e(r.metric.replace('_', ' '))} &middot; "
            f"{_e(_group_text(r.group))}</summary>"
            f"<table><thead><tr><th>policy</th><th>n</th><th>successes</th><th>mean</th>"
            f"<th>{level:.0%} interval</th><th>letters</th><th>excluded</th></tr></thead>"
            f"<tbody>{rows}</tbody></table>"
            + (f"<table><thead><tr><th>verdict</th><th>test</th><th>per-pair alpha</th>"
               f"<th>pairs / rollouts</th><th>stopped at</th><th>p</th><th>p adjusted</th>"
               f"<th>unpaired left out</th></tr></thead><tbody>{pairs}</tbody></table>"
               if r.pairs else "<p>one policy: no pairs</p>")
            + "</details>")


def build_report(comparison: Comparison, *, title: str = "lbmstats report",
                 source: str | None = None, notes: Sequence[str] = (),
                 y_range: str = "full") -> str:
    """The report as one self-contained HTML document (charts, scripts and the JSON result inlined).

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    title : str
        The document's title.
    source : str or None
        The input table's name, shown in the report.
    notes : sequence of str
        Notes shown in the report (e.g. `derived_success_note`).
    y_range : str
        Violin y axis: "full" ([0, 1]) or "auto" (zoomed to the drawn violins).

    Returns
    -------
    str
        The HTML document.
    """
    import vl_convert as vlc

    from lbmstats import __version__
    from lbmstats.plots import _vl_version

    charts = report_charts(comparison, y_range=y_range)
    methods, refs = methods_paragraph(comparison)
    level = comparison.settings.get("interval_level", 0.95)
    settings = "".join(f"<tr><th>{_e(d)}</th><td><code>{_e(k)}</code></td><td>{_e(v)}</td></tr>"
                       for k, d, v in settings_rows(comparison))
    chart_divs = []
    for i, (name, chart) in enumerate(charts):
        chart_divs.append(f"<div class='chart' id='chart-{i}' aria-label='{_e(name)}'></div>"
                          f"<script type='application/json' data-chart='chart-{i}'>"
                          f"{script_json(chart.to_dict())}</script>")
    note_html = "".join(f"<p class='note'>{_e(n)}</p>" for n in notes)
    # vl_convert's stub marks `snippet` as required; the function documents it as optional
    bundle = _inline_script(vlc.javascript_bundle(vl_version=_vl_version()))  # type: ignore[call-arg]
    csp = ("default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; "
           "style-src 'unsafe-inline'; img-src data:; font-src data:")
    machine = script_json(comparison.to_dict())
    ref_html = "".join(f"<li>{_e(r)}</li>" for r in refs)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{_e(csp)}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{_e(title)}</title><style>{_CSS}</style></head>
<body>
<h1>{_e(title)}</h1>
<p>Made by lbmstats {_e(__version__)}{(' from <code>' + _e(source) + '</code>') if source else ''}.</p>
<div id="errors" role="alert"></div>
{note_html}
<h2>Settings</h2>
<table class="settings"><tbody>{settings}</tbody></table>
<h2>Letters</h2>
<p>Compact Letter Display: within a row, policies that share a letter were not shown different
at global alpha = {comparison.alpha:g}; 'a' marks the best mean.</p>
{_letters_table(comparison)}
<h2>Figures</h2>
{''.join(chart_divs)}
<h2>Groups and pairs</h2>
{''.join(_group_table(r, level) for r in comparison.results)}
<h2>Methods</h2>
<p id="methods">{_e(methods)}</p>
<ol id="references">{ref_html}</ol>
<script type="application/json" id="comparison">{machine}</script>
<script>{bundle}</script>
<script>{_RUNNER}</script>
</body></html>
"""


def write_report(comparison: Comparison, path: str | Path, **kwargs: Any) -> Path:
    """Write `build_report` to `path` atomically.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    path : str or Path
        The HTML file.
    **kwargs
        Keyword arguments of `build_report`.

    Returns
    -------
    Path
        The written file.
    """
    from lbmstats.atomic import atomic_write_bytes

    p = Path(path)
    atomic_write_bytes(p, build_report(comparison, **kwargs).encode("utf-8"))
    return p
