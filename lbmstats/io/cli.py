"""`lbmstats import FORMAT FILE... -o rollouts.parquet`: other tools' evaluation results in.

lbmstats/cli.py calls `register(app)`. Each format is a module of lbmstats.io (docs/importers.md).
Every input is read and validated first; the rollout table is then written atomically, so bad
input (one line naming file, record and field, exit code 2) never leaves a file behind.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Callable, Optional

import typer

from lbmstats.errors import UserError

if TYPE_CHECKING:
    import os

    import pandas as pd

    from lbmstats.atomic import Writer
    from lbmstats.io._common import ImportResult

import_app = typer.Typer(help="Import evaluation results of other tools into a rollout table "
                         "(docs/importers.md).", no_args_is_help=True, rich_markup_mode=None)

Files = Annotated[list[Path], typer.Argument(metavar="FILE", help="Input file(s); several make one table.")]
Output = Annotated[Path, typer.Option("-o", "--output", metavar="PATH",
                                      help="Rollout table to write (.parquet).")]
Policies = Annotated[Optional[list[str]], typer.Option(
    "--policy", metavar="NAME", help="Policy label of each file, in file order (repeat per file). Default: the "
    "name of the file's folder.")]


def _bytes_writer(data: bytes) -> Writer:
    """The atomic_write_many writer of `data` (bound now, not when the loop has moved on)."""
    return lambda f: f.write(data)


def _run(files: list[Path], output: Path, build: Callable[[], ImportResult],
         extras: dict[Path, tuple[str, Callable[[ImportResult], bytes]]] | None = None) -> None:
    """Build the ImportResult, validate it, and write it (and `extras`: {path: (flag, render)})
    all-or-nothing, every output path checked before any input is read."""
    import pyarrow.parquet as pq

    from lbmstats.atomic import atomic_write_many, check_output_path
    from lbmstats.entry import error_line
    from lbmstats.schema import to_arrow, validate_rollouts

    extras = extras or {}
    try:
        if output.suffix.lower() not in (".parquet", ".pq"):
            raise UserError(f"{output}: the rollout table is written as Parquet: name it .parquet")
        out = output.resolve()
        for f in files:
            if f.resolve() == out:
                raise UserError(f"{output}: is also an input file; choose another output")
        check_output_path(output, "-o")
        for path, (flag, _render) in extras.items():
            check_output_path(path, flag)
        result = build()
        # validate under the inputs' name (write_rollouts would name the output file)
        source = str(files[0]) if len(files) == 1 else f"the table of {len(files)} files ({files[0]}, ...)"
        df = validate_rollouts(result.df, source=source, group_by=result.group_by)
        table = to_arrow(df)
        # keyed like atomic_write_many's mappings (a dict's key type is invariant)
        writes: dict[str | os.PathLike[str], Writer] = {output: lambda f: pq.write_table(table, f)}
        what: dict[str | os.PathLike[str], str] = {output: "-o"}
        for path, (flag, render) in extras.items():
            data = render(result)
            writes[path], what[path] = _bytes_writer(data), flag
        atomic_write_many(writes, what=what)
    except UserError as e:
        print(error_line("lbmstats", e), file=sys.stderr)
        raise typer.Exit(2) from None
    except OSError as e:
        print(error_line("lbmstats", f"{e.filename or output}: {e.strerror or e}"), file=sys.stderr)
        raise typer.Exit(2) from None
    df = result.df
    for note in result.notes:
        print(f"note: {note}")
    print(f"wrote {len(df)} rollouts ({df['policy'].nunique()} policies, {df['task'].nunique()} tasks) "
          f"to {output}")
    default = ["domain", "condition"]
    by = "" if result.group_by == default else f" --by {','.join(result.group_by)}"
    print(f"next: lbmstats compare {output}{by}")


_DRYAD_HELP = (
    "The paper's Dryad CSVs (schemas A-D; all 20 files but FigS13, which has counts only). "
    "trial = index in the published array.\n\n"
    "Aggregate rows of panels that also have per-task rows are pooled copies: they are not imported "
    "(their letters go to --letters). Pooled-only panels (the data-scaling figures) are imported as "
    "one task with data_fraction. Architecture (DiT-FP, UNet-DP) and variant (Filtered) tokens of "
    "panel names become columns and part of the grouping."
)


@import_app.command("dryad", help=_DRYAD_HELP)
def dryad(
    files: Annotated[list[Path], typer.Argument(metavar="FILE",
                                                help="Dryad CSV(s) of the LBM paper, e.g. Fig2.csv.")],
    output: Output,
    letters: Annotated[Optional[Path], typer.Option(
        "--letters", metavar="PATH", help="Also write the published CLD letters (one row per panel, task, method) to "
        "this CSV: the reference for `compare --against`.")] = None,
) -> None:
    """Convert Dryad CSVs to a rollout table."""
    import pandas as pd

    from lbmstats.io._common import ImportResult
    from lbmstats.io.dryad import grouping, published_letters, read_dryad

    refs: list[pd.DataFrame] = []

    def build() -> ImportResult:
        frames = []
        for f in files:
            frames.append(read_dryad(f))
            refs.append(published_letters(f))
        with_fraction = ["data_fraction" in d.columns for d in frames]
        if any(with_fraction) and not all(with_fraction):
            i = with_fraction.index(not with_fraction[0])
            raise UserError(f"{files[i]}: schemas with and without Fraction (B/D vs A/C) cannot be one "
                            "table; import them separately")
        df = pd.concat(frames, ignore_index=True)
        for col, fill in (("architecture", "unspecified"), ("variant", "none")):
            if col in df.columns:
                df[col] = df[col].fillna(fill)
        return ImportResult(df, group_by=grouping(df))

    def letters_csv(result: ImportResult) -> bytes:
        from lbmstats.safecsv import guard_frame

        return guard_frame(pd.concat(refs, ignore_index=True)).to_csv(index=False).encode()

    extras: dict[Path, tuple[str, Callable[[ImportResult], bytes]]] | None = (
        {letters: ("--letters", letters_csv)} if letters is not None else None)
    if letters is not None and letters.suffix.lower() != ".csv":
        from lbmstats.entry import error_line

        print(error_line("lbmstats", f"--letters {letters}: the letters are written as CSV; use a .csv name"),
              file=sys.stderr)
        raise typer.Exit(2)
    _run(files, output, build, extras)
    if letters is not None:
        print(f"wrote {sum(len(r) for r in refs)} published letter rows to {letters}")


@import_app.command("lerobot")
def lerobot(
    files: Files,
    output: Output,
    policy: Policies = None,
    task: Annotated[str, typer.Option(metavar="NAME", help="Task name for the single-task layout (the file does not "
                                      "record the environment).")] = "task",
    start_seed: Annotated[Optional[int], typer.Option(
        "--start-seed", metavar="N", help="The evaluation's --seed (LeRobot's default 1000): pairs the multi-task "
        "layout, which records no seeds (seed = start + episode index).")] = None,
    unpaired: Annotated[bool, typer.Option("--unpaired", help="Import episodes without seeds as unpaired "
                                           "(no pairs form: compare with --test barnard).")] = False,
) -> None:
    """LeRobot's eval_info.json (per_episode or per_task layout); pairs episodes on the seed."""
    from lbmstats.io.lerobot import read_lerobot_files

    _run(files, output, lambda: read_lerobot_files(files, policy, task=task, start_seed=start_seed,
                                                   unpaired=unpaired))


@import_app.command("lbm_eval")
def lbm_eval(files: Files, output: Output, policy: Policies = None) -> None:
    """TRI lbm_eval's results-*.json; pairs on (skill_type, scenario_index); pending entries are reported."""
    from lbmstats.io.lbm_eval import read_lbm_eval_files

    _run(files, output, lambda: read_lbm_eval_files(files, policy))


@import_app.command("fieldtrial")
def fieldtrial(
    files: Files,
    output: Output,
    task: Annotated[str, typer.Option(metavar="NAME", help="Task name of the study (the export does not record it).")] = "task",
) -> None:
    """fieldtrial's CSV export; pairs on block (randomized blocks) or (cycle, condition) (crossover)."""
    from lbmstats.io.fieldtrial import read_fieldtrial_files

    _run(files, output, lambda: read_fieldtrial_files(files, task=task))


@import_app.command("table")
def table(
    files: Files,
    output: Output,
    map_: Annotated[Optional[str], typer.Option(
        "--map", metavar="COL=COL,...", help="Schema column = file column, comma-separated, e.g. success=is_success,policy=ckpt.")] = None,
    outcomes: Annotated[Optional[str], typer.Option(
        "--outcomes", metavar="SUCCESS/FAILURE", help="How the file writes outcomes, SUCCESS/FAILURE: 1/0, True/False, "
        "success/failure ('|' for several). Default: true/false only.")] = None,
    policy: Annotated[Optional[list[str]], typer.Option(
        "--policy", metavar="NAME", help="Policy label of each file without a policy column (repeat per file).")] = None,
    by: Annotated[Optional[str], typer.Option(metavar="COLUMNS", help="Outer grouping columns the table must be valid "
                                              "for (default domain,condition).")] = None,
) -> None:
    """Any CSV or JSON Lines table, with a column mapping to the rollout schema."""
    from lbmstats.io.table import parse_map, parse_outcomes, read_table_files

    def build() -> ImportResult:
        group_by = [c.strip() for c in by.split(",") if c.strip()] if by else None
        result = read_table_files(files, parse_map(map_), parse_outcomes(outcomes), policy, group_by=group_by)
        if group_by:
            result.group_by = group_by
        return result

    _run(files, output, build)


def register(app: typer.Typer) -> None:
    """Add the `import` sub-app (one command per format) to the main CLI.

    Parameters
    ----------
    app : typer.Typer
        The `lbmstats` app (lbmstats/cli.py).
    """
    app.add_typer(import_app, name="import")
