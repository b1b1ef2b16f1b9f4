"""CLI: one-line errors with exit code 2; train -> checkpoint + loss plot; info."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from lbmstats_policy.checkpoint import load_checkpoint
from lbmstats_policy.cli import app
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


def test_image_size_is_width_by_height_like_the_sim(tmp_path, demos) -> None:
    """`--image-size` is WxH in lbmstats-policy as in lbmstats-sim; the checkpoint keeps (H, W)."""
    import numpy as np

    demos_mod = pytest.importorskip("lbmstats_sim.demos")
    eps = reach_dataset(("reach_0",), n=2, seed=0)
    for e in eps:  # 24 high, 32 wide
        e.obs["images/scene_left"] = np.zeros((len(e.actions), 24, 32, 3), np.uint8)
    cams = tmp_path / "cams.parquet"
    demos_mod.write_episodes(cams, eps)
    base = ["--data", str(cams), "--cameras", "scene_left", "--steps", "1", "--batch-size", "4", "--threads", "1",
            "--no-low-motion-filter", "--no-language"]
    err = _one_line_error(runner.invoke(app, ["train", "-o", str(tmp_path / "a.safetensors"), *base,
                                              "--image-size", "24x32"]))
    assert "--image-size 24x32 (WxH)" in err and "images are 32x24" in err
    err = _one_line_error(runner.invoke(app, ["train", "-o", str(tmp_path / "b.safetensors"), *base,
                                              "--image-size", "32"]))
    assert "--image-size expects WxH" in err
    for size in ([], ["--image-size", "32x24"]):  # read from the demos, or given as WxH: the same (H, W)
        out = tmp_path / f"ok{len(size)}.safetensors"
        res = runner.invoke(app, ["train", "-o", str(out), *base, *size])
        assert res.exit_code == 0, res.output
        assert tuple(load_checkpoint(out).config.image_size) == (24, 32)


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


def test_station_normalizer_is_recorded_shared_and_kept_by_finetuning(tmp_path, demos) -> None:
    import numpy as np

    base = ["--steps", "2", "--batch-size", "8", "--threads", "1", "--no-low-motion-filter"]
    pre = tmp_path / "station.safetensors"
    res = runner.invoke(app, ["train", "--data", str(demos), "-o", str(pre), "--normalizer", "station", *base])
    assert res.exit_code == 0, res.output
    ck = load_checkpoint(pre)
    assert ck.info["normalizer"] == "station"
    a, b = ck.normalizers["reach_0"], ck.normalizers["reach_1"]
    np.testing.assert_array_equal(a.state.lo, b.state.lo)
    np.testing.assert_array_equal(a.action.hi, b.action.hi)
    # finetuning inherits the mode and the very normaliser the pretrained weights read
    ft = tmp_path / "ft.safetensors"
    res = runner.invoke(app, ["train", "--data", str(demos), "--tasks", "reach_1", "--init", str(pre), "-o", str(ft),
                              *base])
    assert res.exit_code == 0, res.output
    ck2 = load_checkpoint(ft)
    assert ck2.info["normalizer"] == "station"
    np.testing.assert_array_equal(ck2.normalizers["reach_1"].state.lo, a.state.lo)
    info = runner.invoke(app, ["info", str(ft)])
    assert "normaliser: station" in info.output
    # the per-source default is recorded too, and a finetune cannot switch modes
    per = tmp_path / "per.safetensors"
    assert runner.invoke(app, ["train", "--data", str(demos), "-o", str(per), *base]).exit_code == 0
    assert load_checkpoint(per).info["normalizer"] == "per-source"
    assert not np.array_equal(load_checkpoint(per).normalizers["reach_0"].state.lo, a.state.lo)
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "--init", str(pre), "-o",
                                              str(tmp_path / "x.safetensors"), "--normalizer", "per-source", *base]))
    assert "station" in err and "finetuning keeps it" in err
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "-o", str(tmp_path / "y.safetensors"),
                                              "--normalizer", "global", *base]))
    assert "--normalizer must be one of per-source, station" in err


def test_old_layout_demos_and_checkpoints_are_refused_in_one_line(tmp_path, demos) -> None:
    import json

    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq
    from safetensors.torch import load as st_load
    from safetensors.torch import save as st_save

    out = str(tmp_path / "m.safetensors")
    # a layout-1 file: no metadata, 72-float objects (what lbmstats_sim 0.1 wrote)
    t = pq.read_table(demos)
    old = t.set_column(t.column_names.index("obs/objects"), "obs/objects",
                       pa.array([[0.0] * 72] * len(t), pa.list_(pa.float32()))).replace_schema_metadata(None)
    pq.write_table(old, tmp_path / "old.parquet")
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(tmp_path / "old.parquet"), "-o", out]))
    assert "old.parquet" in err and "layout 1 (72 object floats)" in err and "re-record" in err
    # this layout but an older task version
    meta = dict(t.schema.metadata)
    meta[b"lbmstats.task_version"] = b"1"
    pq.write_table(t.replace_schema_metadata(meta), tmp_path / "v1.parquet")
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(tmp_path / "v1.parquet"), "-o", out]))
    assert "v1.parquet" in err and "task version 1" in err and "re-record" in err
    # checkpoints: written by this code they carry the layout; without it they are layout 1
    base = ["--steps", "1", "--batch-size", "8", "--threads", "1", "--no-low-motion-filter"]
    for objects in ("--objects", "--no-objects"):
        p = tmp_path / f"ck{objects}.safetensors"
        assert runner.invoke(app, ["train", "--data", str(demos), "-o", str(p), objects, *base]).exit_code == 0
        blob = p.read_bytes()
        n = int.from_bytes(blob[:8], "little")
        m = json.loads(blob[8:8 + n])["__metadata__"]
        assert m["obs_layout"] == "2"
        del m["obs_layout"]
        p.write_bytes(st_save(st_load(blob), metadata=m))
    err = _one_line_error(runner.invoke(app, ["info", str(tmp_path / "ck--objects.safetensors")]))
    assert "ck--objects.safetensors" in err and "layout 1" in err and "retrain" in err
    # a proprio-only policy reads nothing that changed between layouts 1 and 2: it stays loadable
    ck = load_checkpoint(tmp_path / "ck--no-objects.safetensors")
    assert ck.config.objects_dim == 0 and np.isfinite(ck.normalizers["reach_0"].state.lo).all()


def test_train_episodes_subset_records_the_data_fraction_and_resumes(tmp_path, demos) -> None:
    out = tmp_path / "m.safetensors"
    base = ["train", "--data", str(demos), "-o", str(out), "--steps", "4", "--batch-size", "8",
            "--no-low-motion-filter", "--no-language"]
    err = _one_line_error(runner.invoke(app, [*base, "--episodes", "4"]))
    assert "--episodes 4" in err and "reach_0 (3)" in err and "reach_1 (3)" in err
    # a stale state file of another run is refused in one line, and nothing is written
    state = out.with_name(out.name + ".train-state")
    state.write_bytes(b"junk")
    err = _one_line_error(runner.invoke(app, [*base, "--episodes", "2", "--state-every", "2"]))
    assert "train-state" in err and "delete it" in err and not out.exists()
    state.unlink()
    res = runner.invoke(app, [*base, "--episodes", "2", "--state-every", "2"])
    assert res.exit_code == 0, res.output
    ck = load_checkpoint(out)
    assert ck.info["episodes"] == {"reach_0": 2, "reach_1": 2}
    assert ck.info["data_fraction"] == {"reach_0": 2 / 3, "reach_1": 2 / 3}
    assert not state.exists()  # removed once the checkpoint is on disk


def test_preset_sets_the_model_size_and_an_unknown_one_is_one_line(tmp_path, demos) -> None:
    from lbmstats_policy.config import WIDE

    out = tmp_path / "wide.safetensors"
    res = runner.invoke(app, ["train", "--data", str(demos), "-o", str(out), "--steps", "1", "--batch-size", "4",
                              "--threads", "1", "--preset", "wide", "--no-low-motion-filter"])
    assert res.exit_code == 0, res.output
    cfg = load_checkpoint(out).config
    assert (cfg.d_model, cfg.n_layers, cfg.n_heads) == (WIDE["d_model"], WIDE["n_layers"], WIDE["n_heads"])
    err = _one_line_error(runner.invoke(app, ["train", "--data", str(demos), "-o", str(out), "--preset", "huge"]))
    assert "huge" in err and "wide" in err


def test_lang_conditioning_is_stored_and_a_finetune_keeps_its_inits(tmp_path, demos) -> None:
    base = ["--data", str(demos), "--steps", "1", "--batch-size", "4", "--threads", "1", "--no-low-motion-filter"]
    add = tmp_path / "add.safetensors"
    res = runner.invoke(app, ["train", *base, "-o", str(add), "--lang-conditioning", "add"])
    assert res.exit_code == 0, res.output
    assert load_checkpoint(add).config.lang_conditioning == "add"
    ft = tmp_path / "ft.safetensors"
    res = runner.invoke(app, ["train", *base, "-o", str(ft), "--init", str(add)])
    assert res.exit_code == 0, res.output
    assert load_checkpoint(ft).config.lang_conditioning == "add"
    err = _one_line_error(runner.invoke(app, ["train", *base, "-o", str(ft), "--init", str(add),
                                              "--lang-conditioning", "concat"]))
    assert "init checkpoint uses --lang-conditioning add" in err
    err = _one_line_error(runner.invoke(app, ["train", *base, "-o", str(ft), "--lang-conditioning", "film"]))
    assert "film" in err and "concat, add" in err
