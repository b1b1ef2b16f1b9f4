"""The `lbmstats` command line."""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Callable, Iterable, Optional, TypeVar

import typer

from lbmstats.errors import UserError

if TYPE_CHECKING:
    import os

    import pandas as pd
    from rich.console import Console

    from lbmstats.atomic import Writer
    from lbmstats.compare import CompareSettings

_T = TypeVar("_T")

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,  # plain click help: wraps at 80 columns, never cuts option names
                  help="Statistics-first evaluation of robot manipulation policies.")


def _version(value: bool) -> None:
    if value:
        from lbmstats import __version__

        typer.echo(f"lbmstats {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Statistics-first evaluation of robot manipulation policies."""


# The choices of the analysis options: the words of lbmstats.vocabulary (METRIC_CHOICES,
# SUCCESS_TESTS, CORRECTIONS, NULLS, TC_PRIOR_NAMES, MODES), spelled as classes so that mypy can
# check them; tests/test_vocabulary.py checks that they are exactly the vocabulary's tuples.
class Metric(str, Enum):
    auto = "auto"
    success = "success"
    task_completion = "task_completion"
    both = "both"


class Test(str, Enum):
    lai = "lai"
    barnard = "barnard"
    mcnemar = "mcnemar"


class Correction(str, Enum):
    bonferroni = "bonferroni"
    holm = "holm"
    shaffer = "shaffer"


class Null(str, Enum):
    independent = "independent"
    discordant = "discordant"


class TcPrior(str, Enum):
    perks = "perks"
    uniform = "uniform"
    bootstrap = "bootstrap"


class Mode(str, Enum):
    strict = "strict"
    per_direction = "per-direction"



class Format(str, Enum):
    table = "table"
    json = "json"
    csv = "csv"


# The analysis options `compare` and `report` share: declared once, so their meaning cannot drift.
RolloutsArg = Annotated[Optional[Path], typer.Argument(help="Rollout table: .parquet, .csv, .jsonl or a folder of parts.")]
ExampleOpt = Annotated[bool, typer.Option("--example", help="Use the example table that ships with lbmstats.")]
MetricOpt = Annotated[Metric, typer.Option(help="auto = both when the table has task_completion.")]
AlphaOpt = Annotated[float, typer.Option(help="Family-wise error rate per group (over all its pairs).")]
ByOpt = Annotated[Optional[str], typer.Option(
    help="Outer grouping columns, comma-separated (default domain,condition); task is always innermost.")]
TestOpt = Annotated[Test, typer.Option(
    help="Success test: lai (sequential, paired), barnard (exact, unpaired), mcnemar (exact, paired).")]
CorrectionOpt = Annotated[Optional[Correction], typer.Option(
    help="Multiplicity correction over a group's pairs (default: a session export's session_correction, "
         "else bonferroni). For Lai, holm/shaffer pass a decided pair's level on to the rest.")]
OverrideOpt = Annotated[bool, typer.Option(
    "--override-session-correction",
    help="Analyse a session export under another --correction than it was planned with.")]
ModeOpt = Annotated[Mode, typer.Option(
    help="Lai calibration: strict (any false declaration <= alpha) or per-direction.")]
NullOpt = Annotated[Null, typer.Option(
    help="Lai null: independent (worst case p=1/2) or discordant (any within-pair dependence).")]
NMaxOpt = Annotated[Optional[int], typer.Option(
    "--n-max", help="Lai budget in pairs (default: the pairs available, or the session_n_max column of a "
                    "session export).")]
LevelOpt = Annotated[float, typer.Option(help="Credible level of the intervals.")]
SeedOpt = Annotated[int, typer.Option(help="Seed of the Dirichlet posterior draws (task completion).")]
TcPriorOpt = Annotated[TcPrior, typer.Option(
    "--tc-prior", help="Prior of the mean task completion: perks (Dirichlet 1/K, measured coverage of its 95% "
                       "interval 0.927-0.963), uniform (the paper's Dirichlet(1,...,1)) or bootstrap (Bayesian "
                       "bootstrap); docs/posteriors.md.")]
NoAggregateOpt = Annotated[bool, typer.Option("--no-aggregate", help="Skip the pooled aggregate per outer group.")]


def _settings(rollouts: Path, metric: Metric, alpha: float, by: Optional[str], test: Test,
              correction: Optional[Correction], override_session_correction: bool, mode: Mode, null: Null,
              n_max: Optional[int], level: float, seed: int, tc_prior: TcPrior, no_aggregate: bool) -> CompareSettings:
    """The one CompareSettings of a `compare` or `report` run (validated before the table is read)."""
    from lbmstats.compare import CompareSettings

    outer = [c.strip() for c in by.split(",") if c.strip()] if by else None
    return CompareSettings(
        metric=metric.value, alpha=alpha, by=outer, test=test.value,
        correction=correction.value if correction is not None else None,
        override_session_correction=override_session_correction, mode=mode.value, null=null.value, level=level,
        seed=seed, n_max=n_max, aggregate=not no_aggregate, tc_prior=tc_prior.value, source=str(rollouts),
        progress=_progress("comparing groups") if sys.stderr.isatty() else None)


@app.command()
def compare(
    rollouts: RolloutsArg = None,
    example: ExampleOpt = False,
    metric: MetricOpt = Metric.auto,
    alpha: AlphaOpt = 0.05,
    by: ByOpt = None,
    test: TestOpt = Test.lai,
    correction: CorrectionOpt = None,
    override_session_correction: OverrideOpt = False,
    mode: ModeOpt = Mode.strict,
    null: NullOpt = Null.independent,
    n_max: NMaxOpt = None,
    level: LevelOpt = 0.95,
    seed: SeedOpt = 0,
    tc_prior: TcPriorOpt = TcPrior.perks,
    no_aggregate: NoAggregateOpt = False,
    fmt: Optional[Format] = typer.Option(None, "--format", help="Output format (default: from the -o suffix .json/.csv, else table)."),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="Write the output to this file (atomic)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write violin plots: .html (offline), .svg or .png."),
    against: Optional[Path] = typer.Option(None, "--against", help="Check the letters against a table of "
                                           "group, policy, letters (e.g. `import dryad --letters`)."),
    summary: bool = typer.Option(False, "--summary", help="One line of letters per group."),
) -> None:
    """Compare all policies of each (domain, condition, task) group, with letters."""
    from lbmstats import report
    from lbmstats.atomic import atomic_write_many, check_output_path
    from lbmstats.compare import compare as run_compare

    rollouts = _input_table(rollouts, example, seed, n_max)
    if plot is not None and plot.suffix.lower() not in (".html", ".svg", ".png"):
        raise UserError(f"--plot {plot}: unsupported suffix '{plot.suffix}' (use .html, .svg or .png)")
    fmt = _output_format(fmt, output)
    # every output is checked before any work, and written all-or-nothing after it
    for path, what in ((output, "--output"), (plot, "--plot")):
        if path is not None:
            check_output_path(path, what)
    outer = [c.strip() for c in by.split(",") if c.strip()] if by else None
    if (against is not None or summary) and fmt is not Format.table:
        raise UserError("--against and --summary print text: use them with --format table")
    settings = _settings(rollouts, metric, alpha, by, test, correction, override_session_correction, mode, null,
                         n_max, level, seed, tc_prior, no_aggregate)
    df = _read_or_suggest_import(rollouts, outer)
    if against is not None:  # a bad letters table fails before the comparison runs
        from lbmstats.against import read_letters

        letters_ref = read_letters(against)
    result = run_compare(df, settings)
    if against is not None or summary:
        from lbmstats.against import against_text, summary_text

        text = (against_text(result, letters_ref, summary=summary) if against is not None
                else summary_text(result))
    elif fmt is Format.json:
        text = report.to_json(result)
    elif fmt is Format.csv:
        text = report.to_csv(result)
    else:
        text = None
    # keyed like atomic_write_many's mappings (a dict's key type is invariant)
    writes: dict[str | os.PathLike[str], Writer] = {}
    labels: dict[str | os.PathLike[str], str] = {}
    if output is not None:
        content = (text if text is not None else report.to_table_text(result)).encode()
        writes[output], labels[output] = (lambda f: f.write(content)), "--output"
    if plot is not None:
        from lbmstats.plots import chart_bytes, violin_chart

        metrics = sorted({r.metric for r in result.results}, key=["success", "task_completion"].index)
        chart = violin_chart(result, metric=metrics[0], columns=5)
        if len(metrics) > 1:
            import altair as alt
            chart = alt.vconcat(chart, violin_chart(result, metric=metrics[1], columns=5))
        picture = chart_bytes(chart, plot.suffix)
        writes[plot], labels[plot] = (lambda f: f.write(picture)), "--plot"
    if writes:
        atomic_write_many(writes, what=labels)
    if output is None:
        if text is not None:
            sys.stdout.write(text)
        else:
            from rich.console import Console
            report.render(result, Console())
    if plot is not None:
        typer.echo(f"wrote {plot}", err=True)


class ReportFormat(str, Enum):
    html = "html"
    pdf = "pdf"
    png = "png"
    svg = "svg"


class YRange(str, Enum):
    full = "full"
    auto = "auto"


@app.command()
def report(
    rollouts: RolloutsArg = None,
    output: Path = typer.Option(..., "--output", "-o", help="The page (.html), or the stem of the figures "
                                "(report.pdf -> report-success.pdf, ...) with --format pdf|png|svg."),
    example: ExampleOpt = False,
    fmt: ReportFormat = typer.Option(ReportFormat.html, "--format", help="html: one offline page; "
                                     "pdf, png, svg: the figures only (vl-convert)."),
    metric: MetricOpt = Metric.auto,
    alpha: AlphaOpt = 0.05,
    by: ByOpt = None,
    test: TestOpt = Test.lai,
    correction: CorrectionOpt = None,
    override_session_correction: OverrideOpt = False,
    mode: ModeOpt = Mode.strict,
    null: NullOpt = Null.independent,
    n_max: NMaxOpt = None,
    level: LevelOpt = 0.95,
    seed: SeedOpt = 0,
    tc_prior: TcPriorOpt = TcPrior.perks,
    no_aggregate: NoAggregateOpt = False,
    y_range: YRange = typer.Option(YRange.full, "--y-range", help="Violin y axis: full (0 to 1) or auto (zoomed)."),
    title: str = typer.Option("lbmstats report", help="Title of the page."),
) -> None:
    """Write a shareable report: settings, letters, figures, pair tables and a Methods paragraph."""
    from lbmstats import report_html
    from lbmstats.atomic import check_output_path
    from lbmstats.compare import compare as run_compare

    rollouts = _input_table(rollouts, example, seed, n_max)
    if fmt is ReportFormat.html and output.suffix.lower() not in (".html", ".htm"):
        raise UserError(f"-o {output}: the page is HTML, name it .html (or use --format pdf|png|svg)")
    check_output_path(output, "--output")
    outer = [c.strip() for c in by.split(",") if c.strip()] if by else None
    settings = _settings(rollouts, metric, alpha, by, test, correction, override_session_correction, mode, null,
                         n_max, level, seed, tc_prior, no_aggregate)
    df = _read_or_suggest_import(rollouts, outer)
    result = run_compare(df, settings)
    if fmt is ReportFormat.html:
        has_success = any(r.metric == "success" for r in result.results)
        note = report_html.derived_success_note(df) if has_success else None
        report_html.write_report(result, output, title=title, source=str(rollouts),
                                 notes=[note] if note else [], y_range=y_range.value)
        typer.echo(f"wrote {output}", err=True)
    else:
        stem = output.with_suffix("") if output.suffix.lower() == f".{fmt.value}" else output
        for path in report_html.save_figures(result, stem, fmt.value, y_range=y_range.value):
            typer.echo(f"wrote {path}", err=True)


def _input_table(rollouts: Optional[Path], example: bool, seed: int, n_max: Optional[int]) -> Path:
    """The table `compare` and `report` read (the given one, or --example), after the checks of the
    options both share."""
    from lbmstats.lai import N_MAX_LIMIT

    if example == (rollouts is not None):
        raise UserError("give a rollout table, or --example for the one that ships with lbmstats")
    if seed < 0:
        raise UserError(f"--seed must be a non-negative integer (got {seed})")
    if n_max is not None and not 1 <= n_max <= N_MAX_LIMIT:
        raise UserError(f"--n-max must be between 1 and {N_MAX_LIMIT} pairs (got {n_max}); "
                        "see docs/lai.md for the limit")
    if example:
        from lbmstats.examples import example_path
        return example_path()
    assert rollouts is not None
    return rollouts


def _read_or_suggest_import(path: Path, outer: Optional[list[str]]) -> pd.DataFrame:
    """read_rollouts (refusing a table without any ok rollout), and where the file is another
    tool's format, say which importer reads it."""
    from lbmstats.errors import RolloutTableError
    from lbmstats.schema import read_rollouts

    try:
        df = read_rollouts(path, group_by=outer or None)
    except RolloutTableError as e:
        from lbmstats.io import sniff

        fmt = sniff(path)
        if fmt is None:
            raise
        raise UserError(f"{path}: this is not a rollout table but a {fmt} file: convert it first with "
                        f"'lbmstats import {fmt} {path} -o rollouts.parquet'") from e
    if not (df["status"] == "ok").any():
        counts = df["status"].value_counts()
        raise UserError(f"{path}: no rollout has status ok ("
                        + ", ".join(f"{int(n)} {s}" for s, n in counts.items()) + "); nothing to compare")
    return df


_SUFFIX_FORMATS = {".json": Format.json, ".csv": Format.csv}


def _output_format(fmt: Optional[Format], output: Optional[Path]) -> Format:
    """--format, else the one the -o suffix names (.json, .csv), else table; a --format that
    contradicts the suffix (e.g. --format json -o x.csv) is refused rather than writing JSON into
    a .csv file."""
    implied = _SUFFIX_FORMATS.get(output.suffix.lower()) if output is not None else None
    if fmt is None:
        return implied or Format.table
    if implied is not None and fmt is not implied:
        raise UserError(f"--output {output}: the suffix says {implied.value} but --format is {fmt.value}; "
                        "make them agree")
    return fmt


def _progress(description: str) -> Callable[[Iterable[_T]], Iterable[_T]]:
    from rich.progress import track

    return lambda items: track(items, description=description, console=_stderr_console(), transient=True)


def _stderr_console() -> Console:
    from rich.console import Console

    return Console(stderr=True)


_registered = False


def _register_plugins() -> None:
    """Add the commands of the importers and the live sessions (once per process)."""
    global _registered
    if _registered:
        return
    from lbmstats.io.cli import register as register_import
    from lbmstats.session.cli import register as register_session

    register_import(app)
    register_session(app)
    _registered = True


def main(argv: list[str] | None = None) -> None:
    """Entry point of `lbmstats`; never returns (raises SystemExit with the exit code).

    User errors and usage errors become one line on stderr and exit code 2; SIGINT (also when
    inherited as ignored) quits with one "interrupted" line and code 130; an abort exits with 1.

    Parameters
    ----------
    argv : list of str or None
        Arguments without the program name; None reads sys.argv.

    Raises
    ------
    SystemExit
        Always, with the exit code: 0 success, 1 abort, 2 user or usage error, 130 interrupted.
    """
    from lbmstats.entry import error_line, forget_handled_interrupt, run_typer

    try:
        _register_plugins()
        code = run_typer(app, argv, "lbmstats")
    except UserError as e:
        typer.echo(error_line("lbmstats", e), err=True)
        raise SystemExit(2) from None
    except typer.Abort:
        typer.echo("lbmstats: aborted", err=True)
        raise SystemExit(1) from None
    except KeyboardInterrupt:
        forget_handled_interrupt()
        typer.echo("lbmstats: interrupted", err=True)
        raise SystemExit(130) from None
    except typer.TyperException as e:  # click's usage errors: bad option value, missing argument, ...
        ctx = getattr(e, "ctx", None)
        if type(e).__name__ == "NoArgsIsHelpError" and ctx is not None:
            typer.echo(ctx.get_help())
            raise SystemExit(0) from None
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        message = " ".join(e.format_message().split())
        typer.echo(error_line("lbmstats", message) + hint, err=True)
        raise SystemExit(getattr(e, "exit_code", 2)) from None
    raise SystemExit(code)


if __name__ == "__main__":
    main()
