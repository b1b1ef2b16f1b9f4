"""Issue 10, sections 3 and 4: no traceback, no silent wrong answer, exported files safe to open.

Every case the outside attack found has a test here: one line on stderr, exit code 2, no
traceback, and the old output file kept (or nothing written).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lbmstats.schema import write_rollouts

# Single quotes: JSON escapes double quotes as \", which would break the payload's own syntax.
# Embedded raw (vl-convert's template), this name runs in Chromium and sets data-pwned="1".
HOSTILE = "</script><script>document.body.setAttribute('data-pwned','1')</script>"


@dataclass
class Run:
    code: int
    out: str
    err: str


def lbm(*args) -> Run:
    """`lbmstats ARGS` in this process."""
    from lbmstats import cli

    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            cli.main([str(a) for a in args])
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return Run(code, out.getvalue(), err.getvalue())


def one_error(r: Run, prefix: str = "lbmstats: error: ") -> str:
    assert r.code == 2, (r.code, r.out, r.err)
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(prefix), r.err
    assert "Traceback" not in r.err + r.out
    return lines[0]


def write_csv(path: Path, header: list[str], rows: list[list]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def pair_rows(n: int = 6, policies=("A", "B"), task="T") -> list[list]:
    return [[p, task, "true" if t % 2 else "false", t] for p in policies for t in range(n)]


@pytest.fixture
def table(tmp_path) -> Path:
    return write_csv(tmp_path / "t.csv", ["policy", "task", "success", "trial"], pair_rows())


# ------------------------------------------------------------------ file systems for the tests


def _mount_tmpfs(where: Path, options: str) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True)
    return r.returncode == 0


def _umount(where: Path) -> None:
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


@pytest.fixture
def full_disk(tmp_path, monkeypatch):
    """A folder on a one-page (4 KiB) tmpfs holding old.txt ("old"), so any further file content
    fails with ENOSPC; without root, a folder whose writes fail with ENOSPC at fsync (monkeypatched)."""
    mnt = tmp_path / "tiny"
    mounted = _mount_tmpfs(mnt, "size=4k")
    if not mounted:
        mnt.mkdir()
        real = os.fsync

        def fsync(fd):  # noqa: ANN001
            if os.path.realpath(os.readlink(f"/proc/self/fd/{fd}")).startswith(str(mnt.resolve())):
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(fd)

        monkeypatch.setattr(os, "fsync", fsync)
    (mnt / "old.txt").write_text("old")
    yield mnt
    if mounted:
        _umount(mnt)


@pytest.fixture
def read_only(tmp_path):
    """A read-only folder holding old.txt: a read-only tmpfs as root, else chmod 555."""
    mnt = tmp_path / "ro"
    if _mount_tmpfs(mnt, "size=64k"):
        (mnt / "old.txt").write_text("old")
        subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)
        yield mnt
        _umount(mnt)
    else:
        mnt.mkdir()
        (mnt / "old.txt").write_text("old")
        mnt.chmod(0o555)
        yield mnt
        mnt.chmod(0o755)


# ------------------------------------------------------------------ trial beyond int64


@pytest.mark.parametrize("value, message", [
    ("1e30", "out of range"), ("18446744073709551615", "out of range"),
    ("9223372036854775808", "out of range"), ("inf", "not an integer"), ("-inf", "not an integer"),
    ("9007199254740993.0", "out of range"), ("1.5", "not an integer")])
def test_trial_beyond_int64_is_refused(tmp_path, value, message):
    rows = pair_rows()
    rows[0][3] = value
    line = one_error(lbm("compare", write_csv(tmp_path / "t.csv", ["policy", "task", "success", "trial"], rows)))
    assert "row 1 (line 2), column 'trial'" in line and message in line


def test_trial_beyond_int64_refused_in_parquet_and_jsonl(tmp_path):
    df = pd.DataFrame({"policy": ["A", "B"], "task": "T", "success": [True, False],
                       "trial": np.array([2**64 - 1, 2**64 - 1], dtype=np.uint64)})
    df.to_parquet(tmp_path / "u.parquet")
    assert "out of range" in one_error(lbm("compare", tmp_path / "u.parquet"))
    (tmp_path / "t.jsonl").write_text('{"policy":"A","task":"T","success":true,"trial":%d}\n'
                                      '{"policy":"B","task":"T","success":true,"trial":1}\n' % (2**70))
    line = one_error(lbm("compare", tmp_path / "t.jsonl"))  # pandas' reader refuses it first
    assert "column 'trial'" in line or "too big" in line


def test_large_exact_trials_still_pair(tmp_path):
    big = 2**62 + 1  # exact in int64; pairs with itself, not with its float neighbour 2**62
    rows = [["A", "T", "true", big], ["B", "T", "false", big], ["A", "T", "true", 2**62],
            ["B", "T", "true", 2**62]]
    r = lbm("compare", write_csv(tmp_path / "t.csv", ["policy", "task", "success", "trial"], rows),
            "--format", "json")
    assert r.code == 0, r.err
    pair = json.loads(r.out)["results"][0]["pairs"][0]
    assert pair["n_pairs"] == 2 and pair.get("unpaired", 0) == 0


# ------------------------------------------------------------------ accepted but wrong


@pytest.mark.parametrize("column, value, message", [
    ("duration_s", "-1", "must be >= 0"), ("duration_s", "inf", "not a finite number"),
    ("time_to_success_s", "-inf", "not a finite number"), ("data_fraction", "1.5", "must be <= 1"),
    ("started_at", "not-a-date", "not an ISO 8601 timestamp"), ("started_at", "31/01/2025", "ISO 8601"),
    ("n_milestones", "99999999999", "at most")])
def test_bad_values_are_refused_in_one_line(tmp_path, column, value, message):
    rows = [r + ["1" if column == "n_milestones" else ("2025-01-31T10:00:00Z" if column == "started_at" else "0.5")]
            for r in pair_rows()]
    rows[2][4] = value
    r = lbm("compare", write_csv(tmp_path / "t.csv", ["policy", "task", "success", "trial", column], rows))
    line = one_error(r)
    assert f"row 3 (line 4), column '{column}'" in line and message in line
    assert "UserWarning" not in r.err and "dateutil" not in r.err


def test_success_contradicting_task_completion_warns_in_one_line(tmp_path):
    rows = [r + ["1.0" if r[2] == "true" else "0.5"] for r in pair_rows()]
    rows[1][4] = "0.5"  # success with task_completion < 1
    rows[0][4] = "1.0"  # failure with every milestone
    r = lbm("compare", write_csv(tmp_path / "t.csv", ["policy", "task", "success", "trial", "task_completion"], rows),
            "--format", "json")
    assert r.code == 0, r.err
    warn = [x for x in r.err.splitlines() if x]
    assert len(warn) == 2 and all(x.startswith("lbmstats: warning: ") for x in warn), r.err
    assert "success=true with task_completion < 1, first row 2 (line 3)" in warn[0]
    assert "success=false with task_completion = 1, first row 1 (line 2)" in warn[1]
    json.loads(r.out)  # the analysis still ran


def test_all_rows_invalid_is_one_line(tmp_path):
    rows = [r + ["invalid"] for r in pair_rows()]
    line = one_error(lbm("compare", write_csv(tmp_path / "t.csv", ["policy", "task", "success", "trial", "status"], rows)))
    assert "no rollout has status ok (12 invalid)" in line


def test_negative_seed_and_unbounded_budgets_are_refused(table, tmp_path):
    assert "--seed must be a non-negative" in one_error(lbm("compare", "--example", "--seed", "-1"))
    assert "--n-max must be between 1 and 10000" in one_error(lbm("compare", table, "--n-max", "100000000"))
    line = one_error(lbm("plan", "--policies", "A", "B", "--task", "T", "--bundles", "100000000",
                         "-o", tmp_path / "s.lbms"))
    assert "--bundles must be at most 10000" in line and not (tmp_path / "s.lbms").exists()
    assert not (tmp_path / "s.lbms").exists()
    assert "--n-max must be between 1 and 10000" in one_error(lbm("power", "--pa", "0.5", "--pb", "0.6",
                                                                   "--n-max", "100000000"))


def test_output_format_follows_the_suffix(table, tmp_path):
    assert lbm("compare", table, "-o", tmp_path / "x.csv").code == 0
    assert pd.read_csv(tmp_path / "x.csv")["policy"].tolist() == ["A", "B"]
    assert lbm("compare", table, "-o", tmp_path / "x.json").code == 0
    json.loads((tmp_path / "x.json").read_text())
    line = one_error(lbm("compare", table, "--format", "json", "-o", tmp_path / "y.csv"))
    assert "suffix says csv" in line and not (tmp_path / "y.csv").exists()


def test_dryad_output_must_be_parquet(tmp_path):
    r = _dryad(tmp_path, "-o", tmp_path / "x.csv")
    assert r.code == 2 and "Parquet" in r.err and ".parquet" in r.err and not (tmp_path / "x.csv").exists()


# ------------------------------------------------------------------ output paths


def _dryad_csv(tmp_path: Path) -> Path:
    """A schema-A Dryad file: one real panel, one task, two methods (letters start with '=')."""
    from lbmstats.io.dryad import SCHEMAS

    def row(method, xs, letters):
        return ["Fig9A_HW_Seen_Nominal", "TaskOne", method, "[" + ",".join(map(str, xs)) + "]",
                str(sum(xs)), str(len(xs)), repr(sum(xs) / len(xs)), letters]

    p = tmp_path / "Fig9.csv"
    write_csv(p, list(SCHEMAS["A"]), [row("=Single Task", [True, False, True, True], "a"),
                                      row("LBM", [False, False, True, False], "a")])
    return p


def _dryad(tmp_path: Path, *args) -> Run:
    return lbm("import", "dryad", _dryad_csv(tmp_path), *args)


def _session(tmp_path: Path, name: str = "s.lbms", finished: bool = True) -> Path:
    s = tmp_path / name
    assert lbm("plan", "--policies", "A", "B", "--task", "T", "--bundles", "2", "-o", s).code == 0
    if finished:
        from lbmstats.session.store import SessionStore

        with SessionStore(s) as st:
            for b, order in enumerate(st.plan.schedule, start=1):
                for code in order:
                    assert lbm("record", s, "--bundle", b, "--code", code, "--success", "yes").code == 0
    return s


def _commands(tmp_path: Path, table: Path, out: Path) -> dict[str, list]:
    """Every command that writes a file, with `out` as its output."""
    session = tmp_path / "u.lbms"
    if not session.exists():
        _session(tmp_path, "u.lbms")
    return {
        "compare -o": ["compare", table, "-o", out],
        "compare --plot": ["compare", table, "--plot", out.with_suffix(".html") if out.suffix else out],
        "unblind": ["unblind", session, "--key", session.with_suffix(".key"),
                    "-o", out.with_suffix(".parquet") if out.suffix else out],
        "qa --corrections": ["qa", table, table, "--corrections", out.with_suffix(".csv") if out.suffix else out],
        "import dryad": ["import", "dryad", _dryad_csv(tmp_path), "-o", out.with_suffix(".parquet") if out.suffix else out],
    }


def test_output_that_is_a_folder_or_under_a_file(tmp_path, table):
    folder = tmp_path / "folder.parquet"
    folder.mkdir()
    for name, args in _commands(tmp_path, table, folder).items():
        if args[-1] != folder:
            args[-1].mkdir(exist_ok=True)
        line = one_error(lbm(*args))
        assert "is a folder" in line, name
    under = table / "x.txt"
    for name, args in _commands(tmp_path, table, under).items():
        line = one_error(lbm(*args))
        assert "is a file, not a folder" in line, name


def test_unblind_into_a_folder_leaves_the_session_blind(tmp_path):
    s = _session(tmp_path)
    (tmp_path / "d.parquet").mkdir()
    one_error(lbm("unblind", s, "--key", s.with_suffix(".key"), "-o", tmp_path / "d.parquet"))
    from lbmstats.session.store import SessionStore

    with SessionStore(s) as st:
        assert not st.unblinded()


def test_output_in_a_read_only_folder_keeps_the_old_file(tmp_path, table, read_only):
    for name, args in _commands(tmp_path, table, read_only / "old.txt").items():
        line = one_error(lbm(*args))
        assert "cannot write" in line, name
    assert (read_only / "old.txt").read_text() == "old"
    assert sorted(p.name for p in read_only.iterdir()) == ["old.txt"]


def test_full_disk_keeps_the_old_file_and_writes_nothing(tmp_path, table, full_disk):
    old = full_disk / "old.txt"
    for args in (["compare", table, "-o", old], ["qa", table, table, "--corrections", old]):
        line = one_error(lbm(*args))
        assert "no space left" in line and ("old file is kept" in line or "no output was changed" in line)
    assert old.read_text() == "old" and sorted(p.name for p in full_disk.iterdir()) == ["old.txt"]


def test_full_disk_for_one_output_writes_none(tmp_path, full_disk):
    """import dryad -o on a good disk with --letters on the full one: neither is written."""
    r = _dryad(tmp_path, "-o", tmp_path / "out.parquet", "--letters", full_disk / "letters.csv")
    assert r.code == 2 and "no space left" in r.err and "no output was changed" in r.err
    assert not (tmp_path / "out.parquet").exists() and (full_disk / "old.txt").read_text() == "old"
    assert sorted(p.name for p in full_disk.iterdir()) == ["old.txt"]


def test_symlinked_output_is_written_through(tmp_path, table):
    target = tmp_path / "real" / "result.csv"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    assert lbm("compare", table, "-o", link).code == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert pd.read_csv(target)["policy"].tolist() == ["A", "B"]


def test_dryad_letters_into_a_folder_writes_nothing(tmp_path):
    (tmp_path / "letters.csv").mkdir()
    r = _dryad(tmp_path, "-o", tmp_path / "out.parquet", "--letters", tmp_path / "letters.csv")
    assert r.code == 2 and "--letters" in r.err and "is a folder" in r.err
    assert not (tmp_path / "out.parquet").exists()
    r = _dryad(tmp_path, "-o", tmp_path / "out.parquet", "--letters", tmp_path / "l.csv")
    assert r.code == 0, r.err
    assert (tmp_path / "out.parquet").exists() and (tmp_path / "l.csv").exists()


def test_sim_run_refuses_bad_outputs_before_simulating(tmp_path):
    pytest.importorskip("mujoco")
    from lbmstats_sim.cli import main

    (tmp_path / "d.parquet").mkdir()
    for out, message in ((tmp_path / "d.parquet", "is a folder"),
                         (tmp_path / "t.csv" / "x.parquet", "not a folder")):
        (tmp_path / "t.csv").write_text("x")
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = main(["run", "-t", "mug_on_coaster", "-n", "1", "-e", "serial", "-o", str(out)])
        assert rc == 2 and err.getvalue().startswith("lbmstats-sim: error: ") and message in err.getvalue()
        assert err.getvalue().count("\n") == 1
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["run", "-t", "mug_on_coaster", "-s", "-1", "-o", str(tmp_path / "x.parquet")]) == 2


# ------------------------------------------------------------------ sessions and checkpoints


def test_session_without_entries_table_is_one_line(tmp_path):
    s = _session(tmp_path, finished=False)
    con = sqlite3.connect(s)
    con.execute("DROP TABLE entries")
    con.commit()
    con.close()
    for args in (["status", s], ["record", s, "--bundle", "1", "--code", "X", "--success", "yes"],
                 ["unblind", s, "--key", s.with_suffix(".key"), "-o", tmp_path / "x.parquet", "--force"]):
        assert "table entries missing" in one_error(lbm(*args))
    assert not (tmp_path / "x.parquet").exists()


@pytest.mark.parametrize("value", ["inf", "-1", "nan", "1e400"])
def test_record_duration_must_be_finite(tmp_path, value):
    s = _session(tmp_path, finished=False)
    line = one_error(lbm("record", s, "--bundle", "1", "--code", "A", "--success", "yes", "--duration", value))
    assert "--duration must be a finite number" in line


def test_record_notes_success_contradicting_milestones(tmp_path):
    from lbmstats.session.parse import outcome_contradiction

    assert outcome_contradiction(True, [True, False]) == "success although only 1 of 2 milestones were reached"
    assert outcome_contradiction(False, [True, True]) == "failure although every milestone was reached"
    assert outcome_contradiction(True, [True, True]) is None and outcome_contradiction(None, [False]) is None


def _checkpoint(tmp_path: Path, **meta_changes) -> Path:
    torch = pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    from safetensors.torch import save

    from lbmstats_policy.checkpoint import FORMAT, VERSION
    from lbmstats_policy.config import PolicyConfig

    meta = {"format": FORMAT, "version": str(VERSION), "config": PolicyConfig().to_json(), "sources": "[]",
            "instr_source": "{}", "lang_instructions": "[]", "info": "{}"}
    meta.update(meta_changes)
    meta = {k: v for k, v in meta.items() if v is not None}
    p = tmp_path / "c.safetensors"
    p.write_bytes(save({"model.w": torch.zeros(2)}, metadata=meta))
    return p


@pytest.mark.parametrize("change, message", [
    ({"config": None}, "metadata lacks config"),
    ({"config": "{"}, "not JSON"),
    ({"config": "[1, 2]"}, "not a JSON object"),
    ({"config": json.dumps({"d_model": "big"})}, "d_model='big'"),
    ({"config": json.dumps({"horizon": -3})}, "horizon=-3"),
    ({"config": json.dumps({"image_size": [64]})}, "image_size"),
    ({"config": json.dumps({"d_model": 130, "n_heads": 4})}, "not divisible"),
    ({"sources": '["a"]'}, "normaliser tensor"),
    ({"lang_instructions": '["pick"]'}, "lang.emb"),
    ({"info": "[]"}, "info must be a JSON dict"),
    ({"version": "x"}, "version 'x' is not a number")])
def test_malformed_checkpoint_is_one_value_error(tmp_path, change, message):
    from lbmstats_policy.checkpoint import load_checkpoint

    p = _checkpoint(tmp_path, **change)
    with pytest.raises(ValueError) as e:
        load_checkpoint(p)
    assert message in str(e.value) and str(p) in str(e.value) and "\n" not in str(e.value)


def test_wellformed_checkpoint_still_loads(tmp_path):
    from lbmstats_policy.checkpoint import load_checkpoint

    assert load_checkpoint(_checkpoint(tmp_path)).config.d_model == 128


# ------------------------------------------------------------------ SIGINT


def test_sigint_quits_a_background_compare(tmp_path):
    """Started with SIGINT ignored (as `compare … &` in a script is), blocked reading a FIFO:
    SIGINT still quits, with one 'interrupted' line and exit code 130."""
    fifo = tmp_path / "rollouts.csv"
    os.mkfifo(fifo)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    p = subprocess.Popen([sys.executable, "-m", "lbmstats.cli", "compare", str(fifo)], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        time.sleep(3.0)  # start-up, then blocked in open() of the FIFO
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130 and err.strip().splitlines() == ["lbmstats: interrupted"], (p.returncode, err)


_INTERRUPT_IN_EXEC = """
import os, signal, sys, time
import typer
from lbmstats.entry import run_typer
app = typer.Typer()

@app.command()
def slow() -> None:
    # as scipy's import does: code run by exec() of a string, here interrupted inside it
    exec("os.kill(os.getpid(), signal.SIGINT); time.sleep(5)")

@app.command()
def other() -> None:
    pass

raise SystemExit(run_typer(app, ["slow"], "lbmstats"))
"""


@pytest.mark.skipif(sys.version_info >= (3, 14), reason="CPython 3.14 keeps the unhandled-interrupt flag where an "
                    "exec() does not reset it (lbmstats.entry.forget_handled_interrupt)")
def test_an_interrupt_inside_exec_still_exits_with_130(tmp_path):
    """CPython 3.11 flags a KeyboardInterrupt leaving exec("…") as unhandled and, run with -m (as
    `python -m lbmstats.cli`), ends the process by SIGINT (returncode -2) although we caught it:
    the exit code must still be 130."""
    (tmp_path / "interrupt_in_exec.py").write_text(_INTERRUPT_IN_EXEC)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                                        str(tmp_path)]))
    p = subprocess.run([sys.executable, "-m", "interrupt_in_exec"], env=env, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 130 and p.stderr.strip().splitlines() == ["lbmstats: interrupted"], (
        p.returncode, p.stderr)


@pytest.mark.parametrize("entry", ["lbmstats", "lbmstats-sim", "lbmstats-policy"])
def test_every_entry_point_restores_sigint_and_reports_interrupts(entry, monkeypatch, capsys):
    import typer

    from lbmstats.entry import run_typer

    app = typer.Typer()

    @app.command()
    def slow() -> None:
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        raise KeyboardInterrupt

    @app.command()
    def other() -> None:
        pass

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert run_typer(app, ["slow"], entry) == 130
    finally:
        signal.signal(signal.SIGINT, previous)
    assert capsys.readouterr().err == f"{entry}: interrupted\n"
    # the three console scripts go through run_typer
    import inspect

    import lbmstats.cli
    import lbmstats_sim.cli

    sources = [inspect.getsource(lbmstats.cli.main), inspect.getsource(lbmstats_sim.cli.main)]
    try:
        import lbmstats_policy.cli

        sources.append(inspect.getsource(lbmstats_policy.cli.main))
    except ImportError:
        pass
    assert all("run_typer(" in s for s in sources)


# ------------------------------------------------------------------ exported files are safe


def _hostile_table(tmp_path: Path) -> Path:
    rows = [dict(policy=p, task='T&<b>"x"</b>', condition="c</script>\u2028", success=bool(t % 2), trial=t)
            for p in ("A", HOSTILE) for t in range(8)]
    return write_rollouts(pd.DataFrame(rows), tmp_path / "hostile.parquet")


def test_script_safe_json_round_trips_and_has_no_markup():
    from lbmstats.plots import script_safe_json

    obj = {"a": HOSTILE + "<!-- & \u2028\u2029 >", "b": [1.5, None, True]}
    text = script_safe_json(obj)
    assert json.loads(text) == obj
    assert not any(c in text for c in "<>&\u2028\u2029")


@pytest.mark.slow
def test_plot_html_embeds_names_as_data(tmp_path):
    r = lbm("compare", _hostile_table(tmp_path), "--plot", tmp_path / "p.html")
    assert r.code == 0, r.err
    html = (tmp_path / "p.html").read_text()
    assert html.count("</script>") == 2  # the bundle's and the spec's: no name closes a script
    assert "data-pwned" in html and HOSTILE not in html


@pytest.mark.slow
def test_hostile_name_runs_nothing_in_headless_chromium(tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if chromium is None:
        pytest.skip("no chromium on PATH (scripts/setup.sh installs it)")
    assert lbm("compare", _hostile_table(tmp_path), "--plot", tmp_path / "p.html").code == 0
    r = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000",
                        f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", (tmp_path / "p.html").as_uri()],
                       capture_output=True, text=True, timeout=120)
    dom = r.stdout
    assert "<svg" in dom, r.stderr[-2000:]  # the chart rendered ...
    assert "script&gt;&lt;script&gt;document.body.setAttribute" in dom  # ... showing the name as text
    assert 'data-pwned="1"' not in dom  # ... and the script in the name never ran


@pytest.mark.slow
def test_svg_plot_escapes_names(tmp_path):
    import xml.etree.ElementTree as ET

    assert lbm("compare", _hostile_table(tmp_path), "--plot", tmp_path / "p.svg").code == 0
    root = ET.parse(tmp_path / "p.svg").getroot()
    assert not [e for e in root.iter() if e.tag.endswith("script")]
    # the name is there as text (the legend truncates it) and in the marks' aria labels
    assert any((e.text or "").startswith("</script><script>document") for e in root.iter())
    assert any(HOSTILE in v for e in root.iter() for v in e.attrib.values())


def test_markup_and_escape_sequences_in_names_print_literally(tmp_path):
    rows = [dict(policy=p, task="[bold]T[/bold]", success=bool(t % 2), trial=t)
            for p in ("[red]A[/red]", "B\x1b[2J\x1b]0;owned\x07") for t in range(6)]
    table = write_rollouts(pd.DataFrame(rows), tmp_path / "m.parquet")
    r = lbm("compare", table)
    assert r.code == 0, r.err
    assert "[red]A[/red]" in r.out and "[bold]T[/bold]" in r.out
    assert "\x1b" not in r.out and "\x07" not in r.out and "B\\x1b[2J\\x1b]0;owned\\x07" in r.out
    bad = write_csv(tmp_path / "b.csv", ["policy", "task", "success"], [["A\x1b[2J", "T", "maybe\x1b[31m"]])
    line = one_error(lbm("compare", bad))
    assert "\x1b" not in line and "\\x1b[31m" in line


def test_csv_guard_rule():
    from lbmstats.safecsv import guard_cell, guard_frame

    for cell in ("=1+1", "+cmd", "-cmd|' /C calc'!A0", "@SUM(A1)", "\t=1", "\r=1", "-1+2", "=-0.5"):
        assert guard_cell(cell) == "'" + cell
    for cell in ("-0.5", "+3", "-1e-3", "A", "", "a=b", " =1"):
        assert guard_cell(cell) == cell
    df = guard_frame(pd.DataFrame({"policy": ["=HYPERLINK(1)", "-0.5"], "mean": [-0.5, 0.25]}))
    assert df["policy"].tolist() == ["'=HYPERLINK(1)", "-0.5"] and df["mean"].tolist() == [-0.5, 0.25]


def test_compare_csv_guards_formula_names(tmp_path):
    rows = [dict(policy=p, task="@T", success=bool(t % 2), trial=t) for p in ("=cmd|' /C calc'!A0", "-0.5")
            for t in range(6)]
    r = lbm("compare", write_rollouts(pd.DataFrame(rows), tmp_path / "f.parquet"), "--format", "csv")
    assert r.code == 0, r.err
    back = pd.read_csv(io.StringIO(r.out), dtype={"policy": str})
    assert back["policy"].tolist() == ["'=cmd|' /C calc'!A0", "-0.5"] and set(back["task"]) == {"'@T"}
    assert back["mean"].dtype == float
