import numpy as np

from halflow_ref.rng import SplitMix64, fnv1a64, splitmix64_stream
from halflow_ref.network import sample_indices


def test_splitmix_known_values():
    r = SplitMix64(0)  # Vigna's splitmix64.c, same values as src/rng.rs
    assert r.next_u64() == 0xE220A8397B1DCDAF
    assert r.next_u64() == 0x6E789E6AA1B965F4


def test_fnv_known_values():
    assert fnv1a64("") == 0xCBF29CE484222325
    assert fnv1a64("a") == 0xAF63DC4C8601EC8C


def test_vectorised_stream_matches_scalar():
    for seed in (0, 1, 0xFFFFFFFFFFFFFFFF, fnv1a64("sa1.layer0.conv0.weight") ^ 7):
        r = SplitMix64(seed)
        expect = [r.next_u64() for _ in range(1000)]
        assert splitmix64_stream(seed, 1000).tolist() == expect


def test_below_is_high_product_bits():
    r, r2 = SplitMix64(5), SplitMix64(5)
    for n in (1, 2, 3, 1000, 2**40 + 3):
        assert r.below(n) == (r2.next_u64() * n) >> 64


def test_sampling_without_and_with_replacement():
    idx = sample_indices(100, 60, SplitMix64(3))
    assert len(set(idx.tolist())) == 60 and idx.min() >= 0 and idx.max() < 100
    assert not np.array_equal(idx, np.arange(60))  # random order
    assert np.array_equal(idx, sample_indices(100, 60, SplitMix64(3)))
    rep = sample_indices(10, 25, SplitMix64(3))
    assert len(rep) == 25 and set(rep.tolist()) == set(range(10))  # every point at least once


def test_sampling_first_draws_pinned():
    # Partial Fisher-Yates spelled out: j = i + below(m - i), swap.
    r = SplitMix64(42)
    pool = list(range(7))
    for i in range(4):
        j = i + r.below(7 - i)
        pool[i], pool[j] = pool[j], pool[i]
    assert sample_indices(7, 4, SplitMix64(42)).tolist() == pool[:4]


def test_presets():
    from halflow_ref import preset
    assert (preset("ft3d").n, preset("ft3d").n0, preset("ft3d").k0, preset("ft3d").k1) == (8192, 2048, 32, 24)
    assert (preset("kitti").n, preset("kitti").n0, preset("kitti").k0, preset("kitti").k1) == (16384, 4096, 64, 64)
    p = preset(4096)
    assert (p.n, p.n0, p.k0, p.k1) == (4096, 1024, 32, 24)
    import pytest
    for bad in (4000 - 4, 4098):
        with pytest.raises(ValueError):
            preset(bad)


def test_forward_rejects_wrong_point_count():
    import pytest
    from halflow_ref import forward
    with pytest.raises(ValueError, match="needs 8192 points"):
        forward(np.zeros((100, 3)), np.zeros((100, 3)), {}, "ft3d")
