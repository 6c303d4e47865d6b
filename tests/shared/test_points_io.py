import numpy as np
import pytest

from intphys.shared.episode import CorruptEpisodeError
from intphys.shared.points_io import read_point_clouds, write_point_clouds


def test_variable_size_clouds_round_trip_including_empty_frames(tmp_path):
    clouds = [(np.random.rand(k, 3).astype(np.float32), np.full(k, 1 + k % 2, np.uint8)) for k in (4, 0, 7)]
    path = write_point_clouds(tmp_path / "p.h5", clouds, {"episode": "env1_0000", "checkpoint": "x.ckpt"})
    back, attrs = read_point_clouds(path)
    assert [len(p) for p, _ in back] == [4, 0, 7]
    for (p, c), (q, d) in zip(clouds, back):
        np.testing.assert_array_equal(p, q)
        np.testing.assert_array_equal(c, d)
    assert attrs["episode"] == "env1_0000"


def test_corrupt_points_file_is_named(tmp_path):
    path = tmp_path / "p.h5"
    path.write_bytes(b"junk")
    with pytest.raises(CorruptEpisodeError, match=str(path)):
        read_point_clouds(path)
