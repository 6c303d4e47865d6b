"""Episode HDF5 format: schema, atomic writes, corrupt-file errors."""

import h5py
import numpy as np
import pytest

from intphys.shared.episode import CorruptEpisodeError, Episode, read_attrs, read_episode, write_episode


def tiny_episode(T=3, V=2, H=4, N=5) -> Episode:
    rng = np.random.default_rng(0)
    return Episode(
        images=rng.integers(0, 255, (T, V, H, H, 3), dtype=np.uint8),
        masks=rng.integers(0, 3, (T, V, H, H), dtype=np.uint8),
        depth=rng.random((T, V, H, H), dtype=np.float32),
        intrinsics=np.repeat(np.eye(3, dtype=np.float32)[None], V, 0),
        extrinsics=np.repeat(np.eye(4, dtype=np.float32)[None], V, 0),
        positions=rng.random((T, N, 3), dtype=np.float32),
        class_id=np.ones(N, np.uint8),
        shapes={"pusher": {"pose": rng.random((T, 7), dtype=np.float32),
                           "points": rng.random((T, 6, 3), dtype=np.float32)}},
        actions=rng.random((T, 4), dtype=np.float32),
        attrs={"scenario": "granular_push", "setting": "env1", "seed": 0, "dt": 0.033,
               "classes": ["background", "granular", "pusher"], "params": {"grains": 5}, "sim": {"substeps": 3}},
    )


def test_round_trip_keeps_every_array_and_attribute(tmp_path):
    ep = tiny_episode()
    path = write_episode(tmp_path / "e.h5", ep)
    back = read_episode(path)
    for name in ("images", "masks", "depth", "intrinsics", "extrinsics", "positions", "class_id", "actions"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ep, name))
    np.testing.assert_array_equal(back.shapes["pusher"]["points"], ep.shapes["pusher"]["points"])
    assert back.attrs["classes"] == ["background", "granular", "pusher"]
    assert back.attrs["params"] == {"grains": 5}
    assert back.attrs["generator_version"] and back.n_frames == 3
    with h5py.File(path) as f:  # chunked per frame and compressed
        assert f["images"].chunks[0] == 1 and f["images"].compression == "gzip"


def test_frames_slice_and_no_images(tmp_path):
    path = write_episode(tmp_path / "e.h5", tiny_episode(T=5))
    part = read_episode(path, frames=slice(1, 3), images=False)
    assert part.positions.shape == (2, 5, 3) and part.images.size == 0


def test_write_is_atomic_no_partial_file_under_the_final_name(tmp_path, monkeypatch):
    ep = tiny_episode()
    ep.actions = object()  # h5py cannot store it: the write fails midway
    with pytest.raises((AttributeError, TypeError)):   # no .astype, or h5py refuses the type
        write_episode(tmp_path / "e.h5", ep)
    assert not (tmp_path / "e.h5").exists()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "incomplete", "missing"])
def test_corrupt_file_error_names_the_file(tmp_path, damage):
    path = write_episode(tmp_path / "e.h5", tiny_episode())
    if damage == "truncate":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 3])
    elif damage == "garbage":
        path.write_bytes(b"not an hdf5 file at all")
    elif damage == "incomplete":
        with h5py.File(path, "a") as f:
            del f["actions"]
    else:
        path.unlink()
    with pytest.raises(CorruptEpisodeError) as e:
        read_episode(path)
    assert str(path) in str(e.value)
    with pytest.raises(CorruptEpisodeError):
        read_attrs(path)


def test_frame_stride_keeps_every_sth_frame_and_scales_dt(tmp_path):
    ep = tiny_episode(T=7)
    path = write_episode(tmp_path / "e.h5", ep)
    back = read_episode(path, images=False, frame_stride=3)
    assert back.n_frames == 3                                   # frames 0, 3, 6
    np.testing.assert_array_equal(back.positions, ep.positions[[0, 3, 6]])
    np.testing.assert_array_equal(back.shapes["pusher"]["points"], ep.shapes["pusher"]["points"][[0, 3, 6]])
    np.testing.assert_array_equal(back.actions, ep.actions[[0, 3, 6]])
    assert back.attrs["dt"] == pytest.approx(3 * 0.033)
    assert back.attrs["frame_stride"] == 3 and back.attrs["file_n_frames"] == 7 and back.attrs["n_frames"] == 3
    assert "frame_stride" not in read_episode(path, images=False).attrs
    with pytest.raises(ValueError, match="frame_stride=0"):
        read_episode(path, frame_stride=0)


def test_corrupt_dataset_index_is_named(tmp_path):
    from intphys.shared.dataset import DatasetIndex

    (tmp_path / "dataset.json").write_text('{"classes": ["background", ')      # cut mid-write
    with pytest.raises(CorruptEpisodeError, match=r"dataset index .*dataset.json is corrupt.*make it again"):
        DatasetIndex.load(tmp_path, make_cmd="python run.py stage=generate")
    (tmp_path / "dataset.json").write_text("[]")
    with pytest.raises(CorruptEpisodeError, match="no 'classes' entry"):
        DatasetIndex.load(tmp_path)
