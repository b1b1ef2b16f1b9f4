"""CLI: one-line errors with exit code 2; train -> checkpoint + loss plot; info."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from lbmstats_policy.cli import app
from lbmstats_policy.checkpoint import load_checkpoint
from lbmstats_policy.synthetic import reach_dataset

runner = CliRunner()


def _one_line_error(res) -> str:
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert "Traceback" not in res.output and "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    demos_mod = pytest.importorskip("lbmstats_sim.demos")
    p = tmp_path_factory.mktemp("demos") / "reach.parquet"
    demos_mod.write_episodes(p, reach_dataset(("reach_0", "reach_1"), n=3, seed=0))
    return p


def test_train_errors_are_one_line(tmp_path, demos) -> None:
    out = str(tmp_path / "m.safetensors")
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(tmp_path / "none.parquet"), "-o", out]))
    assert "none.parquet" in err and "not found" in err
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "-o", out, "--weights", "reach_0"]))
    assert "TASK=WEIGHT" in err
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "-o", out, "--tasks", "nope"]))
    assert "nope" in err
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "-o", str(tmp_path / "m.pt")]))
    assert ".safetensors" in err
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "-o", out, "--cameras", "scene_left"]))
    assert "scene_left" in err


def test_eval_and_info_reject_bad_checkpoints(tmp_path) -> None:
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    err = _one_line_error(runner.invoke(app, ["eval", str(bad), "--tasks", "mug_on_coaster", "-o",
                                              str(tmp_path / "r.parquet")]))
    assert "bad.safetensors" in err
    _one_line_error(runner.invoke(app, ["info", str(tmp_path / "missing.safetensors")]))


def test_train_writes_checkpoint_and_loss_plot_then_finetunes(tmp_path, demos) -> None:
    out = tmp_path / "pre.safetensors"
    res = runner.invoke(app, ["train", "--data", str(demos), "-o", str(out), "--steps", "3", "--batch-size", "8",
                              "--threads", "1", "--no-low-motion-filter"])
    assert res.exit_code == 0, res.output
    ck = load_checkpoint(out)
    assert sorted(ck.normalizers) == ["reach_0", "reach_1"] and ck.info["steps"] == 3
    png = out.with_suffix(".loss.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ft = tmp_path / "ft.safetensors"
    res = runner.invoke(app, ["train", "--data", str(demos), "--tasks", "reach_1", "--init", str(out), "-o", str(ft),
                              "--steps", "2", "--batch-size", "8", "--threads", "1"])
    assert res.exit_code == 0, res.output
    ck2 = load_checkpoint(ft)
    assert ck2.info["total_steps"] == 5 and ck2.info["init"] == ["reach_0", "reach_1"]
    assert sorted(ck2.normalizers) == ["reach_0", "reach_1"]
    info = runner.invoke(app, ["info", str(ft)])
    assert info.exit_code == 0 and "reach_1" in info.output


def test_eval_label_errors_are_one_line(tmp_path) -> None:
    a, b = tmp_path / "a" / "m.safetensors", tmp_path / "b" / "m.safetensors"
    out = str(tmp_path / "r.parquet")
    err = _one_line_error(runner.invoke(app, ["eval", str(a), str(b), "--tasks", "mug_on_coaster", "-o", out]))
    assert "'m'" in err and "--label" in err
    err = _one_line_error(runner.invoke(app, ["eval", str(a), str(b), "--tasks", "mug_on_coaster", "-o", out,
                                              "--label", "x"]))
    assert "1 label(s) for 2 checkpoint(s)" in err
    assert not Path(out).exists()
