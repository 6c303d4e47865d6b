"""intphys/shared/paths.py: a checkpoint a summary names is found again after the cache moved."""

from pathlib import Path

from intphys.shared.paths import recorded_file


def test_a_recorded_checkpoint_is_read_from_beside_its_summary(tmp_path):
    old = tmp_path / "old" / "datasets" / "fluid_pour" / "small-abc" / "dynamics" / "k1"
    new = tmp_path / "new" / "datasets" / "fluid_pour" / "small-abc" / "dynamics" / "k1"
    new.mkdir(parents=True)
    (new / "best.ckpt").write_bytes(b"weights")
    assert recorded_file(str(old / "best.ckpt"), new) == new / "best.ckpt"           # moved
    old.mkdir(parents=True)
    (old / "best.ckpt").write_bytes(b"weights")
    assert recorded_file(str(old / "best.ckpt"), new) == new / "best.ckpt"           # copied: the copy's own
    assert recorded_file(old / "best.ckpt", old) == old / "best.ckpt"                # where it was written
    assert recorded_file(old / "last.ckpt", new) == old / "last.ckpt"                # nowhere: as recorded
    assert isinstance(recorded_file("best.ckpt", new), Path)
