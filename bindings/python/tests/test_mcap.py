"""halflow.write_mcap: the MCAP `halflow flow DIR -o x.mcap` writes, read with the `mcap` and `mcap-protobuf-support` packages."""

import numpy as np
import pytest
from conftest import KITTI

import halflow

mcap_reader = pytest.importorskip("mcap.reader")
protobuf = pytest.importorskip("mcap_protobuf.decoder")

CLOUD, TF, OBJECTS = "/halflow/flow", "/tf", "/halflow/objects"
FIELDS = ["x", "y", "z", "flow_x", "flow_y", "flow_z", "label"]


def read(path):
    """(topic, schema name, log time, decoded message) of every message, in file order."""
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[protobuf.DecoderFactory()])
        return [(c.topic, s.name, m.log_time, d) for s, c, m, d in reader.iter_decoded_messages(log_time_order=False)]


def rows(cloud):
    """A foxglove.PointCloud's points as a structured array."""
    assert [f.name for f in cloud.fields] == FIELDS
    assert [f.type for f in cloud.fields] == [7] * 6 + [1], "float32 x 6, uint8"
    offsets = [f.offset for f in cloud.fields]
    dtype = np.dtype({"names": FIELDS, "formats": ["<f4"] * 6 + ["u1"], "offsets": offsets, "itemsize": cloud.point_stride})
    return np.frombuffer(cloud.data, dtype)


@pytest.fixture(scope="module")
def kitti_mcaps(engine, cli, tmp_path_factory):
    """The shipped four KITTI scans through the binding and through the CLI."""
    d = tmp_path_factory.mktemp("mcap")
    summary = halflow.write_mcap(engine, KITTI, d / "py.mcap")
    cli("flow", KITTI, "-o", d / "cli.mcap")
    return summary, read(d / "py.mcap"), read(d / "cli.mcap")


def test_the_binding_writes_the_clis_messages(kitti_mcaps):
    summary, py, cli = kitti_mcaps
    assert (summary["pairs"], summary["clouds"], summary["transforms"], summary["scene_updates"]) == (3, 3, 4, 3)
    assert summary["poses"].shape == (4, 3, 4) and summary["poses"][3, 0, 3] > 1.5, "the car drives forward"
    assert [(t, s, lt) for t, s, lt, _ in py] == [(t, s, lt) for t, s, lt, _ in cli]
    for (topic, _, _, a), (_, _, _, b) in zip(py, cli):
        assert a.SerializeToString() == b.SerializeToString(), topic


def test_clouds_transforms_and_objects(kitti_mcaps, engine, cli, tmp_path):
    _, msgs, _ = kitti_mcaps
    by_topic = {t: [m for m in msgs if m[0] == t] for t in (CLOUD, TF, OBJECTS)}
    assert {t: {m[1] for m in v} for t, v in by_topic.items()} == {
        CLOUD: {"foxglove.PointCloud"},
        TF: {"foxglove.FrameTransform"},
        OBJECTS: {"foxglove.SceneUpdate"},
    }
    # No times.txt: 10 Hz from 0.
    assert [m[2] for m in by_topic[TF]] == [0, 100_000_000, 200_000_000, 300_000_000]
    for _, _, log_time, tf in by_topic[TF]:
        assert (tf.parent_frame_id, tf.child_frame_id) == ("odom", "velodyne")
        assert tf.timestamp.ToNanoseconds() == log_time
    # Pair 1 (scans 1 and 2) equals `halflow flow 000001.bin 000002.bin -o x.npy` and its labels.
    cli("flow", KITTI / "000001.bin", KITTI / "000002.bin", "-o", tmp_path / "x.npy")
    _, _, log_time, cloud = by_topic[CLOUD][1]
    assert (log_time, cloud.frame_id) == (100_000_000, "velodyne")
    got = rows(cloud)
    pc1 = halflow.read_cloud(KITTI / "000001.bin")
    assert np.array_equal(np.c_[got["x"], got["y"], got["z"]], pc1)
    flow = np.c_[got["flow_x"], got["flow_y"], got["flow_z"]]
    assert np.array_equal(flow.view(np.uint32), np.load(tmp_path / "x.npy").view(np.uint32))
    assert np.array_equal(got["label"], np.load(tmp_path / "x.labels.npy"))
    for _, _, _, update in by_topic[OBJECTS]:
        assert len(update.deletions) == 1
        assert all(len(e.arrows) == 1 and e.frame_id == "velodyne" for e in update.entities)


def test_arrays_with_stamps_and_a_frame_id(small_engine, tmp_path):
    scans = [halflow.read_cloud(KITTI / f"00000{k}.bin")[::4] for k in range(2)]
    out = halflow.write_mcap(small_engine, scans, tmp_path / "a.mcap", stamps=[1700000000.25, 1700000000.35], frame_id="lidar")
    assert out["pairs"] == 1
    msgs = read(tmp_path / "a.mcap")
    assert [(m[0], m[2]) for m in msgs] == [
        (CLOUD, 1_700_000_000_250_000_000),
        (TF, 1_700_000_000_250_000_000),
        (OBJECTS, 1_700_000_000_250_000_000),
        (TF, 1_700_000_000_350_000_000),
    ]
    assert msgs[0][3].frame_id == "lidar" and msgs[1][3].child_frame_id == "lidar"
    assert len(rows(msgs[0][3])) == len(scans[0])


def test_bad_input_raises_and_leaves_no_file(small_engine, tmp_path):
    scan = halflow.read_cloud(KITTI / "000000.bin")
    with pytest.raises(ValueError, match="at least 2 scans"):
        halflow.write_mcap(small_engine, [scan], tmp_path / "a.mcap")
    with pytest.raises(ValueError, match="2 stamps for 3 scans"):
        halflow.write_mcap(small_engine, [scan] * 3, tmp_path / "a.mcap", stamps=[0.0, 0.1])
    with pytest.raises(ValueError, match="for recordings"):
        halflow.write_mcap(small_engine, KITTI, tmp_path / "a.mcap", topic="/points")
    with pytest.raises(ValueError, match="cannot write"):
        halflow.write_mcap(small_engine, [scan] * 2, tmp_path / "no" / "a.mcap")
    with pytest.raises(ValueError, match="HOST:PORT"):
        halflow.write_mcap(small_engine, [scan] * 2, tmp_path / "a.mcap", serve="nowhere")
    assert list(tmp_path.iterdir()) == []
