"""atomic_write: whole file or old file, ordinary permissions, no temp files left behind."""

from __future__ import annotations

import os

import pytest

from lbmstats.atomic import atomic_write, atomic_write_bytes


def test_atomic_write_gives_umask_permissions(tmp_path) -> None:
    old = os.umask(0o022)
    try:
        p = atomic_write_bytes(tmp_path / "sub" / "a.bin", b"abc")
    finally:
        os.umask(old)
    assert p.read_bytes() == b"abc"
    assert p.stat().st_mode & 0o777 == 0o644


def test_failed_write_keeps_the_old_file_and_no_temp(tmp_path) -> None:
    p = atomic_write_bytes(tmp_path / "a.txt", b"old")

    def boom(f) -> None:  # noqa: ANN001
        f.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(p, boom)
    assert p.read_bytes() == b"old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.txt"]


def test_temp_file_beside_is_hidden_next_to_the_target_with_the_usual_or_given_mode(tmp_path) -> None:
    from pathlib import Path

    from lbmstats.atomic import temp_file_beside, usual_file_mode

    target = tmp_path / "out.parquet"
    old = os.umask(0o027)
    try:
        assert usual_file_mode() == 0o640
        fd, tmp = temp_file_beside(target)
        os.close(fd)
        fd2, tmp2 = temp_file_beside(target, 0o600)
        os.close(fd2)
    finally:
        os.umask(old)
    for t, mode in ((tmp, 0o640), (tmp2, 0o600)):
        p = Path(t)
        assert p.parent == tmp_path and p.name.startswith(".out.parquet.") and p.name.endswith(".tmp")
        assert p.stat().st_mode & 0o777 == mode
    assert not target.exists()
