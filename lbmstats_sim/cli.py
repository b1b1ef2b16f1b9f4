"""`lbmstats-sim`: run paired campaigns, record demonstrations, render initial conditions, list tasks.

Bad input prints one line `lbmstats-sim: error: ...` and exits with code 2 (no traceback).
"""
from __future__ import annotations

import os
import sys

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  rich_markup_mode=None,  # plain click help: wraps at 80 columns, never cuts option names
                  help="MuJoCo bimanual tabletop scenarios that produce lbmstats rollout tables.")


def _version(value: bool) -> None:
    if value:
        from lbmstats import __version__

        typer.echo(f"lbmstats-sim {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """The version option; the commands are below."""


# bad user input (reported as one line, exit code 2): lbmstats' one user-error class
from lbmstats.errors import UserError as UsageError  # noqa: E402


def _split_specs(values: list[str], kind: str) -> list[str]:
    """Split comma/space separated specs; a token that only continues the previous spec
    (key=value of a degraded policy, or a kind of a shift: condition) is glued back to it."""
    from .conditions import ALL_KINDS

    out: list[str] = []
    for v in values:
        for tok in v.replace(";", ",").replace(" ", ",").split(","):
            tok = tok.strip()
            if not tok:
                continue
            cont = (kind == "policy" and "=" in tok and ":" not in tok) or \
                   (kind == "condition" and tok in ALL_KINDS and out and out[-1].startswith("shift:"))
            if cont and out:
                out[-1] += "," + tok
            else:
                out.append(tok)
    return out


def _size(text: str | None, option: str = "--image-size") -> tuple[int, int] | None:
    """The command line's WxH as the code's (H, W) (lbmstats.action_observation.parse_image_size)."""
    from lbmstats.action_observation import parse_image_size

    if text is None:
        return None
    try:
        return parse_image_size(text, option)
    except ValueError as e:
        raise UsageError(str(e)) from None


MENAGERIE_HELP = ("local mujoco_menagerie checkout: draw the FR3 arms with its meshes (visual only; "
                  "default $LBMSTATS_MENAGERIE)")


def _use_menagerie(path: str | None) -> None:
    """Validate the checkout and export it as $LBMSTATS_MENAGERIE, which every env (also in process
    workers, which inherit the environment) takes as its default."""
    from .menagerie import ENV_VAR, load_fr3_meshes, resolve_menagerie

    if path == "":  # explicit "no meshes", also overriding the environment variable
        os.environ.pop(ENV_VAR, None)
        return
    root = resolve_menagerie(path)
    if root is None:
        return
    try:
        load_fr3_meshes(root)
    except ValueError as e:
        raise UsageError(str(e)) from None
    os.environ[ENV_VAR] = str(root)


def _check_outputs(out: str, predicates: bool) -> None:
    """Refuse, before any simulation, an output that cannot be written (a folder, under a file,
    read-only): the table, its resumable chunk folder and the predicates sidecar."""
    from lbmstats.atomic import check_output_path

    from .campaign import predicates_path

    check_output_path(out, "--out")
    check_output_path(os.path.join(str(out) + ".chunks", "chunk.parquet"), "--out (chunk folder)")
    if predicates:
        check_output_path(predicates_path(out), "--out (predicates file)")


@app.command()
def run(
    tasks: list[str] = typer.Option([], "--tasks", "-t", help="task names (comma separated or repeated), or 'all' "
                                    "(station backend)"),
    policies: list[str] = typer.Option(["expert"], "--policies", "-p",
                                       help="expert, expert:noise=0.02,lag=2 or module:callable (repeat or comma separate)"),
    conditions: list[str] = typer.Option(["nominal"], "--conditions", "-c",
                                         help="nominal, distribution_shift, physical_shift, shift:<kind>,..."),
    trials: int = typer.Option(10, "--trials", "-n", help="trials per (task, condition, policy)"),
    seed: int = typer.Option(0, "--seed", "-s", help="campaign seed (same trials for every policy)"),
    out: str = typer.Option(..., "--out", "-o", help="output rollout table (.parquet)"),
    executor: str = typer.Option("process", "--executor", "-e", help="serial, process or ray"),
    workers: int | None = typer.Option(None, "--workers", "-w", help="workers (default: all cores)"),
    image_size: str | None = typer.Option(None, "--image-size", help="WxH (width x height, pixels) of rendered cameras, e.g. 128x96"),
    cameras: list[str] = typer.Option([], "--cameras", help="cameras to render each step (slower)"),
    chunk_size: int = typer.Option(10, "--chunk-size", help="trials per resumable chunk"),
    predicates: bool = typer.Option(False, "--predicates", help="also write <out stem>.predicates.parquet "
                                    "(per-step milestone values)"),
    menagerie: str | None = typer.Option(None, "--menagerie", help=MENAGERIE_HELP),
    backend: str = typer.Option("station", "--backend", "-b", help="station (our MuJoCo station) or gymnasium"),
    env: list[str] = typer.Option([], "--env", help="gymnasium backend: env id or module:factory (repeat or comma "
                                  "separate); each is a task"),
    success_key: str = typer.Option("is_success", "--success-key", help="gymnasium: info key of the success signal"),
    success: str | None = typer.Option(None, "--success", help="gymnasium: success function module:callable "
                                       "(env, obs, info) -> bool, instead of --success-key"),
    success_at: str = typer.Option("any", "--success-at", help="gymnasium: any (latched, ends the episode) or final"),
    milestone_keys: list[str] = typer.Option([], "--milestone-keys", help="gymnasium: info keys read as milestones"),
    max_steps: int | None = typer.Option(None, "--max-steps", help="gymnasium: episode limit (default: env spec)"),
    env_kwargs: str | None = typer.Option(None, "--env-kwargs", help="gymnasium: JSON object of env kwargs"),
    ray_address: str | None = typer.Option(None, "--ray-address", help="executor ray: address of a running "
                                           "cluster (HOST:PORT or auto); default: a local loopback cluster"),
) -> None:
    """Run a paired campaign and write the rollout table."""
    from .campaign import run_campaign
    from .policy import parse_policy

    try:
        be, task_list, conds = _backend_from_options(
            backend, tasks, conditions, env, success_key, success, success_at, milestone_keys, max_steps, env_kwargs,
            image_size, cameras)
        pols = {p: parse_policy(p) for p in _split_specs(policies, "policy")}
        if ray_address is not None and executor != "ray":
            raise ValueError(f"--ray-address needs --executor ray, got {executor!r}")
    except ValueError as e:
        raise UsageError(str(e)) from None
    if trials < 1:
        raise UsageError(f"--trials must be >= 1, got {trials}")
    if not out.endswith(".parquet"):
        raise UsageError(f"--out must end with .parquet, got {out!r}")
    if seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {seed}")
    _check_outputs(out, predicates)
    _use_menagerie(menagerie)
    # run_campaign checks the backend first (e.g. unknown env id, no success key): ValueError -> exit 2
    df = run_campaign(task_list, pols, conds, trials, seed, executor=executor, workers=workers, out=out,
                      chunk_size=chunk_size, predicates=predicates, backend=be, ray_address=ray_address)
    ok = df[df["status"] == "ok"]
    summary = ok.groupby(["task", "condition", "policy"])["success"].agg(["mean", "size"])
    typer.echo(summary.to_string())
    n_fail = int((df["status"] != "ok").sum())
    typer.echo(f"wrote {len(df)} rollouts to {out}" + (f" ({n_fail} infra_failure)" if n_fail else ""))


def _backend_from_options(backend, tasks, conditions, env, success_key, success, success_at, milestone_keys,
                          max_steps, env_kwargs, image_size, cameras):
    """(backend, tasks, conditions) of `run`'s options; ValueError with a one-line reason."""
    from .backends import BACKENDS

    conds = _split_specs(conditions, "condition")
    if backend == "station":
        from .backends.station import StationBackend
        from .tasks import TASKS

        if env:
            raise ValueError("--env needs --backend gymnasium (the station's tasks are --tasks)")
        task_list = _split_specs(tasks, "task")
        if not task_list:
            raise ValueError("--tasks is required for the station backend (see `lbmstats-sim tasks`)")
        if task_list == ["all"]:
            task_list = sorted(TASKS)
        be = StationBackend(image_size=_size(image_size), cameras=tuple(_split_specs(cameras, "camera")))
        be.check(task_list, conds)
        return be, task_list, conds
    if backend == "gymnasium":
        import json

        from .backends.gymnasium import GymnasiumBackend

        if tasks:
            raise ValueError("--tasks is for the station backend; name gymnasium envs with --env")
        if cameras or image_size:
            raise ValueError("--cameras/--image-size are station options; pass render settings in --env-kwargs")
        envs = [e.strip() for v in env for e in v.split(",") if e.strip()]
        if not envs:
            raise ValueError("--backend gymnasium needs --env ENV_ID or --env module:factory")
        kwargs = {}
        if env_kwargs:
            try:
                kwargs = json.loads(env_kwargs)
            except json.JSONDecodeError as e:
                raise ValueError(f"--env-kwargs is not JSON: {e}") from None
            if not isinstance(kwargs, dict):
                raise ValueError("--env-kwargs must be a JSON object")
        keys = tuple(_split_specs(milestone_keys, "milestone"))
        be = GymnasiumBackend(success_key=success_key, success=success, success_at=success_at,
                              milestone_keys=keys, max_steps=max_steps, env_kwargs=kwargs)
        return be, envs, conds
    raise ValueError(f"unknown backend {backend!r}; use {' or '.join(BACKENDS)}")


@app.command()
def render(
    task: str = typer.Option(..., "--task", "-t"),
    seed: int = typer.Option(0, "--seed", "-s", help="trial seed of the initial condition"),
    condition: str = typer.Option("nominal", "--condition", "-c"),
    out: str = typer.Option(..., "--out", "-o", help="PNG file"),
    cameras: list[str] = typer.Option(["scene_left", "scene_right"], "--cameras"),
    size: str = typer.Option("320x240", "--size", help="WxH (width x height, pixels) per camera image"),
    menagerie: str | None = typer.Option(None, "--menagerie", help=MENAGERIE_HELP),
) -> None:
    """Picture of an initial condition: nominal row, then the condition's row if it is not nominal."""
    from .conditions import condition_kinds
    from .render import initial_condition_image, write_png
    from .station import CAMERAS
    from .tasks import get_task

    try:
        get_task(task)
        condition_kinds(condition)
    except ValueError as e:
        raise UsageError(str(e)) from None
    cams = tuple(_split_specs(cameras, "camera"))
    bad = [c for c in cams if c not in CAMERAS]
    if bad:
        raise UsageError(f"unknown camera(s) {bad}; known: {', '.join(CAMERAS)}")
    if not out.lower().endswith(".png"):
        raise UsageError(f"--out must end with .png, got {out!r}")
    _use_menagerie(menagerie)
    img = initial_condition_image(task, seed, condition, cams, _size(size, "--size"))  # type: ignore[arg-type]
    write_png(out, img)
    typer.echo(f"wrote {out} ({img.shape[1]}x{img.shape[0]})")


@app.command()
def demos(
    task: str = typer.Option(..., "--task", "-t"),
    n: int = typer.Option(10, "--n", help="number of (successful) episodes"),
    seed: int = typer.Option(0, "--seed", "-s", help="first trial seed"),
    policy: str = typer.Option("expert", "--policy", "-p"),
    out: str = typer.Option(..., "--out", "-o", help="episodes file (.parquet)"),
    condition: str = typer.Option("nominal", "--condition", "-c"),
    image_size: str | None = typer.Option(None, "--image-size", help="WxH (width x height, pixels) of the "
                                          "recorded camera images (default 128x128 with --cameras)"),
    cameras: list[str] = typer.Option([], "--cameras"),
) -> None:
    """Record demonstration episodes (docs/sim.md describes the file format)."""
    from .conditions import condition_kinds
    from .demos import record_demos, write_episodes
    from .policy import parse_policy
    from .tasks import get_task

    try:
        get_task(task)
        condition_kinds(condition)
        fac = parse_policy(policy)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if n < 1:
        raise UsageError(f"--n must be >= 1, got {n}")
    cams = tuple(_split_specs(cameras, "camera"))
    eps = record_demos(task, n, seed, fac, condition=condition, image_size=_size(image_size), cameras=cams)
    write_episodes(out, eps)
    typer.echo(f"wrote {len(eps)} episodes ({sum(len(e.actions) for e in eps)} steps) to {out}")


@app.command("tasks")
def list_tasks() -> None:
    """List scenarios, tasks, milestones and timeouts."""
    from .tasks import TASKS

    for t in TASKS.values():
        typer.echo(f"{t.name:20s} {t.scenario_name:10s} {len(t.milestone_names)} milestones, "
                   f"{t.timeout_s:.0f} s  \"{t.instruction}\"")


def main(argv: list[str] | None = None) -> int:
    """Console entry point of `lbmstats-sim`.

    Parameters
    ----------
    argv : list of str or None
        Arguments without the program name; None reads sys.argv.

    Returns
    -------
    int
        The exit code: 0, 1 when aborted, 2 for bad input, 130 when interrupted.
    """
    from lbmstats.entry import error_line, forget_handled_interrupt, run_typer

    try:
        return run_typer(app, argv, "lbmstats-sim")
    except UsageError as e:
        typer.echo(error_line("lbmstats-sim", e), err=True)
        return 2
    except typer.Exit as e:
        return int(e.exit_code or 0)
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 1
    except KeyboardInterrupt:
        forget_handled_interrupt()
        typer.echo("lbmstats-sim: interrupted", err=True)
        return 130
    except Exception as e:
        # click (vendored by typer) usage errors carry format_message/exit_code
        if hasattr(e, "format_message") and hasattr(e, "exit_code"):
            msg = e.format_message()
            if msg:
                typer.echo(error_line("lbmstats-sim", msg), err=True)
            return 2
        if isinstance(e, (ValueError, FileNotFoundError)):
            typer.echo(error_line("lbmstats-sim", e), err=True)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
