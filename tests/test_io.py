import pytest

from armctl._io import atomic_open


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "result.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="disk full"), atomic_open(target) as fh:
        fh.write(b"half")
        raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.npz"]


def test_successful_write_replaces(tmp_path):
    target = tmp_path / "p.toml"
    with atomic_open(target, "w", encoding="utf-8") as fh:
        fh.write("k1 = 1.0\n")
    assert target.read_text(encoding="utf-8") == "k1 = 1.0\n"
    assert len(list(tmp_path.iterdir())) == 1
