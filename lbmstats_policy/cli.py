"""`lbmstats-policy`: train / finetune / evaluate DiT diffusion policies on lbmstats_sim tasks."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, no_args_is_help=True,
                  rich_markup_mode=None,  # plain click help: wraps at 80 columns, never cuts option names
                  help="DiT diffusion policies for the lbmstats sim tasks.")


def _version(value: bool) -> None:
    if value:
        from lbmstats import __version__

        typer.echo(f"lbmstats-policy {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """The version option; the commands are below."""


# bad input (reported as one line, exit code 2): lbmstats' one user-error class
from lbmstats.errors import UserError  # noqa: E402


def _fail(msg: str) -> None:
    from lbmstats.entry import error_line

    typer.echo(error_line("lbmstats-policy", msg), err=True)
    raise typer.Exit(2)


def _split(values: Optional[list[str]]) -> list[str]:
    out: list[str] = []
    for v in values or []:
        out.extend(x.strip() for x in v.split(",") if x.strip())
    return out


def _parse_weights(values: Optional[list[str]]) -> dict[str, float]:
    w: dict[str, float] = {}
    for item in _split(values):
        name, sep, val = item.partition("=")
        try:
            if not sep:
                raise ValueError
            w[name] = float(val)
        except ValueError:
            raise UserError(f"--weights expects TASK=WEIGHT, got {item!r}") from None
    return w


def _parse_size(text: Optional[str]) -> Optional[tuple[int, int]]:
    """The command line's WxH as the code's (H, W) (lbmstats.action_observation.parse_image_size)."""
    from lbmstats.action_observation import parse_image_size

    if not text:
        return None
    try:
        return parse_image_size(text, "--image-size")
    except ValueError as exc:
        raise UserError(str(exc)) from None


def _read_demos(paths: list[Path]):  # noqa: ANN202 - list of lbmstats_sim Episodes
    try:
        from lbmstats_sim.demos import DemoFormatError, read_episodes
    except ImportError as exc:
        raise UserError(f"reading demonstrations needs lbmstats_sim.demos ({exc})") from None
    eps = []
    for p in paths:
        if not p.exists():
            raise UserError(f"{p}: demonstration file not found")
        try:
            eps.extend(read_episodes(p))
        except DemoFormatError as exc:  # already one line naming the file, its layout and what to do
            raise UserError(str(exc)) from None
        except (OSError, ValueError, KeyError) as exc:
            raise UserError(f"{p}: cannot read demonstrations ({exc})") from None
    if not eps:
        raise UserError(f"{', '.join(map(str, paths))}: no episodes")
    return eps


@app.command()
def train(
    data: Annotated[list[Path], typer.Option("--data", help="demonstrations (lbmstats_sim demos Parquet); repeatable")],
    out: Annotated[Path, typer.Option("-o", "--out", help="checkpoint to write (.safetensors)")],
    tasks: Annotated[Optional[list[str]], typer.Option("--tasks", help="tasks to train on (comma list); default all")] = None,
    init: Annotated[Optional[Path], typer.Option("--init", help="finetune from this checkpoint")] = None,
    steps: Annotated[int, typer.Option(min=1)] = 2000,
    batch_size: Annotated[int, typer.Option(min=1)] = 64,
    lr: Annotated[float, typer.Option(min=0.0)] = 1e-3,
    warmup: Annotated[int, typer.Option(min=0)] = 100,
    seed: int = 0,
    threads: Annotated[int, typer.Option(min=1, help="torch threads; 1 is fastest on a shared machine "
                                          "(idle threads busy-wait); parallelise with processes")] = 1,
    episodes: Annotated[Optional[int], typer.Option(
        min=1, help="use only the first N episodes of each task (data-fraction studies; the checkpoint "
                    "records the fraction)")] = None,
    state_every: Annotated[int, typer.Option(
        min=0, help="write a resumable training state (OUT.train-state) every N steps; a rerun with the "
                    "same inputs continues from it (0: off)")] = 500,
    preset: Annotated[str, typer.Option(help="model size: small, wide or paper")] = "small",
    objects: Annotated[bool, typer.Option("--objects/--no-objects", help="condition on privileged object state")] = True,
    cameras: Annotated[Optional[list[str]], typer.Option("--cameras", help="cameras to condition on (comma list)")] = None,
    image_size: Annotated[Optional[str], typer.Option(help="WxH (width x height, pixels) of the demos' images; default: read from the demos")] = None,
    language: Annotated[bool, typer.Option("--language/--no-language")] = True,
    lang_conditioning: Annotated[Optional[str], typer.Option(
        help="how the instruction enters: concat (joins the state in the observation MLP) or add (its own "
             "embedding added to the conditioning vector); default concat, or the --init checkpoint's")] = None,
    inference_steps: Annotated[int, typer.Option(min=1)] = 10,
    low_motion_filter: Annotated[bool, typer.Option("--low-motion-filter/--no-low-motion-filter")] = True,
    weights: Annotated[Optional[list[str]], typer.Option("--weights", help="TASK=WEIGHT batch balance")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="loss-curve PNG (default: next to the checkpoint)")] = None,
    save_every: Annotated[int, typer.Option(min=0, help="also write OUT-stepN.safetensors every N steps")] = 0,
    min_snr_gamma: Annotated[float, typer.Option(min=0.0, help="min-SNR loss weight cap (0: plain ε-MSE)")] = 5.0,
    parametrization: Annotated[str, typer.Option(help="x0 (ε̂ via an x̂0 head) or eps (direct ε̂)")] = "x0",
    normalizer: Annotated[Optional[str], typer.Option(
        help="per-source (one normaliser per task), station (one over all sources) or workspace (station, "
             "with every object's position on one shared range per axis); default per-source, or the --init "
             "checkpoint's")] = None,
) -> None:
    """Pretrain on many tasks, finetune (--init) on one, or train single-task from scratch."""
    try:
        _train(data, out, _split(tasks), init, steps, batch_size, lr, warmup, seed, threads, preset, objects,
               _split(cameras), _parse_size(image_size), language, inference_steps, low_motion_filter,
               _parse_weights(weights), plot, save_every, min_snr_gamma, parametrization, normalizer,
               episodes, state_every, lang_conditioning)
    except (UserError, ValueError) as exc:
        _fail(str(exc))


def _train(data, out, tasks, init, steps, batch_size, lr, warmup, seed, threads, preset, objects, cameras,
           image_size, language, inference_steps, low_motion_filter, weights, plot, save_every=0, min_snr_gamma=5.0,
           parametrization="x0", normalizer=None, episodes=None, state_every=0,
           lang_conditioning=None) -> None:  # noqa: ANN001
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from .checkpoint import load_checkpoint, save_checkpoint
    from .config import LANG_CONDITIONINGS, PRESETS, PolicyConfig
    from .plot import loss_curve_png
    from .train import NORMALIZER_MODES, TrainConfig, state_path_for
    from .train import train as run_train

    if preset not in PRESETS:
        raise UserError(f"--preset must be one of {sorted(PRESETS)}, got {preset!r}")
    if normalizer is not None and normalizer not in NORMALIZER_MODES:
        raise UserError(f"--normalizer must be one of {', '.join(NORMALIZER_MODES)}, got {normalizer!r}")
    if out.suffix != ".safetensors":
        raise UserError(f"{out}: the checkpoint name must end in .safetensors")
    all_episodes = _read_demos(data)
    episodes, fractions = _first_episodes(all_episodes, episodes, tasks)
    init_ck = load_checkpoint(init) if init else None
    if lang_conditioning is not None and lang_conditioning not in LANG_CONDITIONINGS:
        raise UserError(f"--lang-conditioning must be one of {', '.join(LANG_CONDITIONINGS)}, got {lang_conditioning!r}")
    if init_ck is not None and lang_conditioning not in (None, init_ck.config.lang_conditioning):
        raise UserError(f"{init}: the init checkpoint uses --lang-conditioning {init_ck.config.lang_conditioning}; "
                        f"a finetune keeps its init's architecture (drop --lang-conditioning {lang_conditioning})")
    objects_dim = 0
    if objects:
        first = episodes[0].obs.get("objects")
        if first is None:
            raise UserError(f"{data[0]}: demonstrations have no 'objects' state (use --no-objects)")
        objects_dim = int(first.shape[1])
    if cameras and image_size is None:
        key = f"images/{cameras[0]}"
        if key not in episodes[0].obs:
            raise UserError(f"{data[0]}: demonstrations have no images for camera {cameras[0]!r}")
        image_size = tuple(episodes[0].obs[key].shape[1:3])
    elif cameras and f"images/{cameras[0]}" in episodes[0].obs:  # the size evaluation renders must be the demos'
        from lbmstats.action_observation import format_image_size

        have = tuple(episodes[0].obs[f"images/{cameras[0]}"].shape[1:3])
        if have != tuple(image_size):
            raise UserError(f"--image-size {format_image_size(image_size)} (WxH), but the demos' {cameras[0]!r} "
                            f"images are {format_image_size(have)}")
    cfg = PolicyConfig(objects_dim=objects_dim, cameras=tuple(cameras), image_size=image_size or (64, 64),
                       use_language=language, num_inference_steps=inference_steps, parametrization=parametrization,
                       lang_conditioning=lang_conditioning or "concat", **PRESETS[preset])
    tcfg = TrainConfig(steps=steps, batch_size=batch_size, lr=lr, warmup_steps=min(warmup, steps), seed=seed,
                       threads=threads, low_motion_filter=low_motion_filter, weights=weights,
                       min_snr_gamma=min_snr_gamma, normalizer=normalizer)
    with Progress(TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(), TextColumn("loss {task.fields[loss]}"),
                  TimeRemainingColumn(), transient=False) as prog:
        bar = prog.add_task("train", total=steps, loss="-")

        plain = not sys.stderr.isatty()  # a log file: also print a line every 100 steps

        def tick(step: int, loss: float) -> None:
            if step % 10 == 0 or step == steps - 1:
                prog.update(bar, completed=step + 1, loss=f"{loss:.4f}")
            if plain and (step + 1) % 100 == 0:
                print(f"step {step + 1}/{steps} loss {loss:.4f}", file=sys.stderr, flush=True)

        def snap(step: int, ck) -> None:  # noqa: ANN001
            save_checkpoint(ck, out.with_name(f"{out.stem}-step{step}.safetensors"))

        state = state_path_for(out)
        res = run_train(episodes, cfg, tcfg, tasks=tasks or None, init=init_ck, progress=tick,
                        snapshot_every=save_every, snapshot=snap, state_path=state if state_every else None,
                        state_every=state_every)
    if fractions:
        res.checkpoint.info["data_fraction"] = fractions
    save_checkpoint(res.checkpoint, out)
    if state_every:
        state.unlink(missing_ok=True)  # the checkpoint is on disk: the run is complete
    resumed = f", resumed at step {res.resumed_from} from {state.name}" if res.resumed_from else ""
    typer.echo(f"wrote {out} ({steps} steps{resumed}, {res.seconds:.0f} s, {res.samples_per_s:.0f} samples/s, "
               f"final loss {res.checkpoint.info['final_loss']:.4f})")
    # the checkpoint is safe on disk: a failing plot must not turn a finished run into a crash
    try:
        png = loss_curve_png(res.losses, plot or out.with_suffix(".loss.png"), title=f"{out.name}: DDPM loss")
    except Exception as exc:  # noqa: BLE001 - reported, and the run still succeeded
        typer.echo(f"warning: loss curve not written ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})",
                   err=True)
    else:
        typer.echo(f"loss curve {png}")


def _first_episodes(episodes: list, n: int | None, tasks: list[str] | None) -> tuple[list, dict[str, float]]:
    """The first `n` episodes of each task (file order) and each task's fraction n/available;
    a task with fewer than `n` episodes is a UserError."""
    if n is None:
        return episodes, {}
    by: dict[str, list] = {}
    for e in episodes:
        by.setdefault(e.task, []).append(e)
    short = {t: len(v) for t, v in by.items() if len(v) < n and (not tasks or t in tasks)}
    if short:
        raise UserError(f"--episodes {n}: the data has fewer episodes of "
                        + ", ".join(f"{t} ({k})" for t, k in sorted(short.items())))
    keep = {id(e) for v in by.values() for e in v[:n]}
    return [e for e in episodes if id(e) in keep], {t: n / len(v) for t, v in sorted(by.items())}


@app.command("eval")
def evaluate(
    ckpts: Annotated[list[Path], typer.Argument(help="checkpoint(s) (.safetensors); several give one paired campaign")],
    tasks: Annotated[list[str], typer.Option("--tasks", help="tasks (comma list)")],
    out: Annotated[Path, typer.Option("-o", "--out", help="rollout table to write (.parquet)")],
    conditions: Annotated[Optional[list[str]], typer.Option("--conditions")] = None,
    trials: Annotated[int, typer.Option(min=1)] = 200,
    seed: int = 0,
    label: Annotated[Optional[list[str]], typer.Option(
        help="policy label(s) in the table, one per checkpoint (comma list; default: file stems)")] = None,
    executor: Annotated[str, typer.Option(help="serial, process or ray")] = "process",
    workers: Annotated[Optional[int], typer.Option(min=1)] = None,
    inference_steps: Annotated[Optional[int], typer.Option(min=1)] = None,
    source: Annotated[Optional[str], typer.Option(help="normaliser source to use (default: by instruction)")] = None,
) -> None:
    """Run a sim campaign of the checkpoint(s) through lbmstats_sim and write one rollout table.

    Every policy runs the same trial seeds (same initial conditions), so the table is paired and
    `lbmstats compare` can use Lai's paired test on it."""
    try:
        _eval(ckpts, _split(tasks), out, _split(conditions) or ["nominal"], trials, seed, _split(label), executor,
              workers, inference_steps, source)
    except (UserError, ValueError) as exc:
        _fail(str(exc))


def _labels(ckpts: list[Path], labels: list[str]) -> list[str]:
    """One distinct label per checkpoint: the given ones, else the file stems."""
    if labels and len(labels) != len(ckpts):
        raise UserError(f"--label gives {len(labels)} label(s) for {len(ckpts)} checkpoint(s)")
    names = labels or [c.stem for c in ckpts]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"two checkpoints share the label {dup[0]!r}; give distinct --label values")
    return names


def _eval(ckpts, tasks, out, conditions, trials, seed, labels, executor, workers, inference_steps, source) -> None:  # noqa: ANN001
    from .checkpoint import load_checkpoint
    from .receding_horizon import CheckpointPolicyFactory

    if not ckpts:
        raise UserError("give at least one checkpoint")
    if not tasks:
        raise UserError("--tasks is empty")
    names = _labels(ckpts, labels)
    loaded = [load_checkpoint(c) for c in ckpts]  # validates every file before any sim work
    for path, ck in zip(ckpts, loaded):
        if source is not None and source not in ck.normalizers:
            raise UserError(f"--source {source!r} is not in {path} (has {sorted(ck.normalizers)})")
    sizes = {tuple(ck.config.image_size) for ck in loaded if ck.config.cameras}
    if len(sizes) > 1:
        from lbmstats.action_observation import format_image_size

        raise UserError(f"the checkpoints expect different image sizes (WxH) "
                        f"{', '.join(map(format_image_size, sorted(sizes)))}; evaluate them separately")
    cameras = tuple(dict.fromkeys(cam for ck in loaded for cam in ck.config.cameras))
    try:
        from lbmstats_sim.campaign import run_campaign
    except ImportError as exc:
        raise UserError(f"evaluation needs lbmstats_sim.campaign ({exc})") from None
    from lbmstats.schema import write_rollouts

    from .text import TextEncoder

    instructions = _task_instructions(tasks)
    text = TextEncoder()  # shared: MiniLM loads at most once, only for instructions no checkpoint has cached
    policies = {}
    for name, path in zip(names, ckpts):
        fac = CheckpointPolicyFactory(str(path), source=source, num_inference_steps=inference_steps)
        policies[name] = fac.with_instructions(instructions, text=text)
    # finished chunks are kept beside `out` until it is written, so an interrupted evaluation resumes
    # (a chunk's key hashes each checkpoint's content: a retrained file is never reused)
    partial = out.with_name(f".{out.name}.partial.parquet")
    df = run_campaign(tasks, policies, conditions, trials, seed, executor=executor, workers=workers,
                      out=partial, image_size=next(iter(sizes)) if sizes else None, cameras=cameras)
    fractions = {name: ck.info.get("data_fraction") or {} for name, ck in zip(names, loaded)}
    if any(fractions.values()):  # the share of each task's demonstrations a policy was trained on
        df["data_fraction"] = [float(fractions[p].get(t, float("nan"))) for p, t in zip(df["policy"], df["task"])]
    write_rollouts(df, out)
    import shutil

    partial.unlink(missing_ok=True)
    shutil.rmtree(partial.with_name(partial.name + ".chunks"), ignore_errors=True)
    ok = df[df["status"] == "ok"] if "status" in df else df
    summary = ok.groupby(["policy", "task", "condition"])["success"].agg(["mean", "size"]) if len(ok) else None
    typer.echo(f"wrote {out} ({len(df)} rollouts)")
    if summary is not None:
        for (pol, task, cond), row in summary.iterrows():
            typer.echo(f"  {pol} {task} [{cond}]: success {row['mean']:.3f} over {int(row['size'])} trials")


def _task_instructions(tasks: list[str]) -> list[str]:
    """Instructions (and paraphrases) the sim may give for `tasks`, so workers need no text encoder."""
    try:
        from lbmstats_sim import tasks as sim_tasks  # type: ignore[attr-defined]
    except ImportError:
        return []
    out: list[str] = []
    get = getattr(sim_tasks, "get_task", None)
    for t in tasks:
        spec = get(t) if callable(get) else None
        if spec is None:
            continue
        for attr in ("instruction", "instructions", "paraphrases"):
            v = getattr(spec, attr, None)
            if isinstance(v, str):
                out.append(v)
            elif isinstance(v, (list, tuple)):
                out.extend(str(x) for x in v)
    return out


@app.command()
def info(ckpt: Annotated[Path, typer.Argument(help="checkpoint (.safetensors)")]) -> None:
    """Print a checkpoint's configuration, sources and training record."""
    from .checkpoint import load_checkpoint

    try:
        ck = load_checkpoint(ckpt)
    except ValueError as exc:
        _fail(str(exc))
    typer.echo(f"config: {ck.config.to_json()}")
    typer.echo(f"sources: {sorted(ck.normalizers)} (normaliser: {ck.info.get('normalizer', 'per-source')})")
    typer.echo(f"instructions: {ck.instr_source}")
    typer.echo(f"info: {ck.info}")


def main() -> None:
    """Console-script entry point (SIGINT quits with one "interrupted" line, lbmstats.entry)."""
    import click

    from lbmstats.entry import error_line, run_typer

    try:
        code = run_typer(app, None, "lbmstats-policy")
    except UserError as exc:  # e.g. an output that cannot be written
        typer.echo(error_line("lbmstats-policy", exc), err=True)
        code = 2
    except click.exceptions.ClickException as exc:
        exc.show()
        code = exc.exit_code
    except click.exceptions.Abort:
        typer.echo("lbmstats-policy: aborted", err=True)
        code = 1
    sys.exit(code)


if __name__ == "__main__":
    main()
