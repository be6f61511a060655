"""halflow_ref.lidar: KITTI .bin reading refuses what is not whole records."""
import numpy as np
import pytest

from halflow_ref.lidar import read_velodyne, read_velodyne_records


def test_whole_records_are_read_and_partial_ones_refused(tmp_path):
    rec = np.arange(12, dtype="<f4").reshape(3, 4)
    good = tmp_path / "good.bin"
    good.write_bytes(rec.tobytes())
    np.testing.assert_array_equal(read_velodyne_records(good), rec)
    np.testing.assert_array_equal(read_velodyne(good), rec[:, :3])
    # 17 bytes holds four whole floats: a count of floats would pass it.
    for size in (17, 20, 47):
        bad = tmp_path / f"bad{size}.bin"
        bad.write_bytes(rec.tobytes()[:size])
        with pytest.raises(ValueError, match=f"bad{size}.bin: size {size} bytes"):
            read_velodyne(bad)
