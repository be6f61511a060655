import math

import numpy as np

from halflow_ref import check_weights, load_manifest
from halflow_ref.random_weights import random_weights, scale_offset, tensor
from halflow_ref.rng import SplitMix64, fnv1a64


def scalar_tensor(seed, name, shape):
    """The documented algorithm, one element at a time."""
    scale, offset = scale_offset(name, shape)
    r = SplitMix64(seed ^ fnv1a64(name))
    vals = []
    for _ in range(int(np.prod(shape))):
        u = ((r.next_u64() >> 40) + 0.5) * 2.0 ** -23 - 1.0
        vals.append(np.float32(u * scale + offset))
    return np.array(vals, np.float32).reshape(shape)


def test_vectorised_equals_scalar_bit_exact():
    for name, shape in [("sa1.layer0.conv0.weight", [6, 16]), ("fc2.bias", [3]),
                        ("l1_cost_volume.CV_xyz.bn.moving_variance", [64]), ("flow3.weight", [256, 3])]:
        a, b = tensor(7, name, shape), scalar_tensor(7, name, shape)
        assert a.tobytes() == b.tobytes(), name


def test_constants_and_ranges():
    assert scale_offset("sa1.layer0.conv0.weight", [6, 16]) == (math.sqrt(2.0) * math.sqrt(3.0 / 6), 0.0)
    assert scale_offset("flow1.weight", [128, 3]) == (0.1 * math.sqrt(3.0 / 128), 0.0)
    assert scale_offset("flow1.bias", [3]) == (0.01, 0.0)
    assert scale_offset("fc1.bias", [128]) == (0.1, 0.0)
    assert scale_offset("fc1.bn.moving_variance", [128]) == (0.5, 1.0)
    w = random_weights(1)
    check_weights(w)
    for t in load_manifest():
        a = w[t["name"]]
        scale, offset = scale_offset(t["name"], t["shape"])
        assert a.dtype == np.float32
        assert np.all(np.abs(a.astype(np.float64) - offset) <= scale * (1 + 1e-6))
    assert w["fc1.bn.moving_variance"].min() > 0.5


def test_deterministic_and_seed_dependent():
    a, b, c = random_weights(1), random_weights(1), random_weights(2)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["fc1.weight"], c["fc1.weight"])
    assert not np.array_equal(a["sa1.layer1.conv0.bias"], a["sa1.layer2.conv0.bias"][:32])


def test_pinned_values():
    # Frozen so that a change of the algorithm is noticed (Rust pins the same values).
    t = tensor(1, "sa1.layer0.conv0.weight", [6, 16])
    assert t.ravel()[:4].view(np.uint32).tolist() == [0x3F4163F9, 0x3F78493D, 0x3E1405A4, 0xBE01334C]
    t = tensor(1, "fc1.bn.moving_variance", [128])
    assert t[:3].view(np.uint32).tolist() == [0x3F2C9DF4, 0x3F31B718, 0x3F9E55C7]
