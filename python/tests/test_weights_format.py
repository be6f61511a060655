import json

import numpy as np
import pytest

from halflow_ref import convert_tfnames, load_manifest, read_safetensors, write_safetensors
from halflow_ref.tfbundle import is_optimiser_state, read_index
from halflow_ref.weights import HEADS, check_weights


def test_safetensors_roundtrip(tmp_path):
    t = {"a.weight": np.arange(6, dtype=np.float32).reshape(2, 3), "idx": np.array([3, -1], np.int32),
         "s": np.float32(2.5).reshape(())}
    p = tmp_path / "x.safetensors"
    write_safetensors(p, t, {"k": "v"})
    back, meta = read_safetensors(p)
    assert meta == {"k": "v"} and set(back) == set(t)
    for k in t:
        assert back[k].dtype == t[k].dtype and np.array_equal(back[k], t[k])
    raw = p.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    assert (8 + n) % 8 == 0 and json.loads(raw[8:8 + n])["a.weight"]["dtype"] == "F32"


def test_safetensors_rejects_truncated(tmp_path):
    p = tmp_path / "x.safetensors"
    write_safetensors(p, {"a": np.zeros(4, np.float32)})
    p.write_bytes(p.read_bytes()[:-4])
    with pytest.raises(ValueError, match="bad data_offsets"):
        read_safetensors(p)


def test_manifest_covers_released_index(fixtures):
    index = read_index(fixtures / "halflow-official.ckpt.index")
    assert len(index) == 1125
    model = {k: v for k, v in index.items() if not is_optimiser_state(k)}
    assert len(model) == 478
    assert all(v["dtype"] == 1 for v in model.values())  # DT_FLOAT
    trainable = sum(int(np.prod(v["shape"])) for k, v in model.items() if "moving_" not in k)
    assert trainable == 4_740_559
    manifest = load_manifest()
    by_tf = {t["tf_name"]: t for t in manifest}
    assert len(by_tf) == len(manifest) == 478
    for name, e in model.items():
        assert name in by_tf, name
        assert by_tf[name]["tf_shape"] == e["shape"], name
        assert int(np.prod(by_tf[name]["shape"])) == int(np.prod(e["shape"]))
    assert set(by_tf) == set(model)


def test_manifest_naming_is_mechanical():
    for t in load_manifest():
        tf, ours = t["tf_name"], t["name"]
        expect = tf.replace("/", ".").replace(".weights", ".weight").replace(".biases", ".bias")
        assert ours == expect
        if ours.endswith(".weight"):
            assert len(t["shape"]) == 2 and t["tf_shape"][-2:] == t["shape"]
            assert all(d == 1 for d in t["tf_shape"][:-2])
        else:
            assert t["shape"] == t["tf_shape"]
    names = {t["name"] for t in load_manifest()}
    for h in HEADS:  # the heads are the only convs without BatchNorm
        assert f"{h}.weight" in names and f"{h}.bn.gamma" not in names
    no_bn = {n[:-len(".weight")] for n in names if n.endswith(".weight") and n.replace(".weight", ".bn.gamma") not in names}
    assert no_bn == set(HEADS)


def test_convert_tfnames(fixtures):
    path = fixtures / "official-graph-ft3d" / "weights-tfnames.safetensors"
    w = convert_tfnames(path)
    check_weights(w)
    tf, _ = read_safetensors(path)
    assert np.array_equal(w["sa1.layer0.conv0.weight"], tf["sa1/layer0/conv0/weights"][0, 0])
    assert np.array_equal(w["fc2.weight"], tf["fc2/weights"][0])
    assert np.array_equal(w["fc1.bn.moving_variance"], tf["fc1/bn/moving_variance"])
    del w["fc2.bias"]
    with pytest.raises(ValueError, match="missing tensor fc2.bias"):
        check_weights(w)
