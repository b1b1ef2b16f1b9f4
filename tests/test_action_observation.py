"""The sim <-> policy contract module: numpy only, one rot6d rule, the object-slot layout."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from lbmstats import action_observation as ao


def test_contract_module_imports_neither_torch_nor_mujoco() -> None:
    code = ("import sys, lbmstats.action_observation; "
            "print(','.join(m for m in ('torch', 'mujoco') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""


def _rot(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_rot6d_rows_roundtrip_scale_and_noise() -> None:
    rng = np.random.default_rng(0)
    mats = np.stack([_rot(rng) for _ in range(50)])
    r6 = ao.matrix_to_rot6d(mats)
    np.testing.assert_array_equal(r6, mats[:, :2, :].reshape(50, 6))  # first two ROWS, row-major
    np.testing.assert_allclose(ao.rot6d_to_matrix(r6), mats, atol=1e-12)
    np.testing.assert_allclose(ao.rot6d_to_matrix(3.0 * r6), mats, atol=1e-12)  # any positive scale
    # single vectors (the sim's path) and a flat 9-vector encode/decode like the batch
    np.testing.assert_allclose(ao.rot6d_to_matrix(r6[7]), mats[7], atol=1e-12)
    np.testing.assert_array_equal(ao.matrix_to_rot6d(mats[7].reshape(9)), r6[7])
    noisy = ao.rot6d_to_matrix(r6 + rng.normal(scale=0.05, size=r6.shape))
    np.testing.assert_allclose(noisy @ np.swapaxes(noisy, 1, 2), np.broadcast_to(np.eye(3), noisy.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(noisy), 1.0, atol=1e-12)


@pytest.mark.parametrize("bad, what", [
    ([0, 0, 0, 0, 1, 0], "zero"), ([1e-7, 0, 0, 0, 1, 0], "zero"),
    ([1, 2, 3, 2, 4, 6], "parallel"), ([1, 0, 0, 0, 0, 0], "parallel"),
    ([np.nan, 0, 0, 0, 1, 0], "NaN or inf"), ([1, 0, 0, 0, -np.inf, 0], "NaN or inf"),
])
def test_degenerate_rot6d_is_refused_by_default(bad, what) -> None:
    with pytest.raises(ao.DegenerateRotationError, match=what):
        ao.rot6d_to_matrix(np.array(bad, dtype=float))
    assert issubclass(ao.DegenerateRotationError, ValueError)


def test_degenerate_rot6d_completion_is_the_documented_rotation() -> None:
    c = lambda v: ao.rot6d_to_matrix(np.array(v, dtype=float), complete=True)  # noqa: E731
    np.testing.assert_array_equal(c([0, 0, 0, 0, 0, 0]), np.eye(3))  # x := e_x, y := e_y (least aligned)
    np.testing.assert_allclose(c([0, 0, 0, 0, 0, 5]), [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
    np.testing.assert_allclose(c([0, 2, 0, 0, 1, 0]), [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-12)
    with pytest.raises(ao.DegenerateRotationError):
        c([np.nan] * 6)  # non-finite is never completed


def test_object_slots_encode_and_passthrough_mask() -> None:
    assert ao.OBJECTS_DIM == ao.SLOT_DIM * len(ao.OBJECT_VOCABULARY) == 180
    assert len(set(ao.OBJECT_VOCABULARY)) == len(ao.OBJECT_VOCABULARY)
    r = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    v = ao.encode_objects({"plate": (np.array([0.4, 0.1, 0.01]), r)})
    i = ao.slot_of("plate")
    np.testing.assert_array_equal(v[10 * i:10 * i + 10], [0.4, 0.1, 0.01, 0, -1, 0, 1, 0, 0, 1])
    assert np.count_nonzero(v) == np.count_nonzero(v[10 * i:10 * i + 10])
    pos, r6, present = ao.object_slot(v, "plate")
    assert present and not ao.object_slot(v, "mug")[2]
    np.testing.assert_array_equal(ao.rot6d_to_matrix(r6), r)
    with pytest.raises(KeyError, match="teapot"):
        ao.slot_of("teapot")
    m = ao.objects_passthrough_mask(ao.OBJECTS_DIM).reshape(-1, ao.SLOT_DIM)
    assert m[:, 3:10].all() and not m[:, :3].any()
    with pytest.raises(ValueError, match="layout 1"):
        ao.objects_passthrough_mask(ao.LAYOUT_1_OBJECTS_DIM)
    assert ao.describe_layout(72).startswith("layout 1") and ao.describe_layout(180).startswith("layout 2")
    # action/proprio rotation masks: the slices the normaliser leaves alone
    assert np.flatnonzero(ao.rot_mask(ao.ACTION_DIM, ao.ACTION_ROT_SLICES)).tolist() == [*range(3, 9), *range(12, 18)]
    assert np.flatnonzero(ao.rot_mask(ao.PROPRIO_DIM, ao.PROPRIO_ROT_SLICES)).tolist() == [
        *range(3, 9), *range(12, 18), *range(21, 27)]


def test_single_vector_fast_path_equals_the_batched_decoder() -> None:
    rng = np.random.default_rng(3)
    v = rng.normal(size=(200, 6))
    v[0] = 0.0
    v[1, 3:] = 2 * v[1, :3]
    v[2] = [1, 1, 0, 2, 2, 0]
    v[3, :3] = 0.0
    batched = ao.rot6d_to_matrix(v, complete=True)
    for i, x in enumerate(v):
        np.testing.assert_allclose(ao.rot6d_to_matrix(x, complete=True), batched[i], rtol=0, atol=1e-14)
    for x in v[4:20]:
        np.testing.assert_allclose(ao.rot6d_to_matrix(x), ao.rot6d_to_matrix(x[None])[0], rtol=0, atol=1e-14)
    for bad in v[:4]:
        with pytest.raises(ao.DegenerateRotationError):
            ao.rot6d_to_matrix(bad)


# ----------------------------------------------------------------- --image-size (one reading in every CLI)
@pytest.mark.parametrize("text, hw", [("128x96", (96, 128)), ("320X240", (240, 320)), (" 64 x 8 ", (8, 64)),
                                      ("2048x2048", (2048, 2048))])
def test_image_size_is_width_by_height_returned_height_first(text: str, hw: tuple[int, int]) -> None:
    assert ao.parse_image_size(text) == hw
    assert ao.parse_image_size(ao.format_image_size(hw)) == hw  # format is the inverse


@pytest.mark.parametrize("text, msg", [("64", "expects WxH"), ("64x", "expects WxH"), ("64x48x3", "expects WxH"),
                                       ("-8x8", "expects WxH"), ("1_0x10", "expects WxH"), ("a x b", "expects WxH"),
                                       ("4x64", "8..2048"), ("64x4096", "8..2048"), ("0x0", "8..2048")])
def test_bad_image_size_is_one_line_naming_the_option(text: str, msg: str) -> None:
    with pytest.raises(ValueError, match=msg) as e:
        ao.parse_image_size(text, "--size")
    assert str(e.value).startswith("--size") and repr(text) in str(e.value) and "\n" not in str(e.value)
