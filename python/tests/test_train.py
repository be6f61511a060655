"""The trainer: its JAX network is the oracle's network, its data and
checkpoints round-trip, and training lowers the loss. Skipped without JAX."""
import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402
import optax  # noqa: E402

from halflow_ref import network, random_weights  # noqa: E402
from halflow_train import checkpoint, data, model  # noqa: E402

PRESET = network.preset(4096)


def cloud(seed, n=PRESET.n):
    r = np.random.default_rng(seed)
    return (r.uniform([-8, -1, 1], [8, 3, 30], (n, 3))).astype(np.float32)


def one_pair_dataset(root, seed):
    """A KITTI-layout folder (HPLFlowNet pc1/pc2.npy) with one translated pair: ROOT."""
    pair = root / "train" / "0000000"
    pair.mkdir(parents=True)
    pc1 = cloud(seed)
    np.save(pair / "pc1.npy", pc1)
    np.save(pair / "pc2.npy", pc1 + np.array([0.1, 0.0, 0.5], np.float32))
    return root


def split(w):
    params = {k: jnp.asarray(v) for k, v in w.items() if not model.is_state(k)}
    state = {k: jnp.asarray(v) for k, v in w.items() if model.is_state(k)}
    return params, state


def test_jax_inference_matches_oracle():
    w = random_weights.random_weights(1)
    pc1 = cloud(1)
    pc2 = pc1 + np.array([0.3, 0.0, 0.8], np.float32) + np.random.default_rng(2).normal(0, 0.02, pc1.shape).astype(np.float32)
    ref = network.forward(pc1, pc2, w, PRESET)["flow_l0"]
    params, state = split(w)
    got = np.asarray(model.make_predict(PRESET)(params, state, pc1, pc2))
    err = np.abs(got - ref).max(axis=1)
    # float32 vs float64: a rare near-tie may pick another neighbour; nearly all points agree closely.
    assert np.mean(err < 1e-3 * (1 + np.abs(ref).max())) > 0.99, np.sort(err)[-10:]


def test_training_lowers_the_loss_and_resumes(tmp_path):
    params, state = model.init_params(0)
    params = {k: jnp.asarray(v) for k, v in params.items()}
    state = {k: jnp.asarray(v) for k, v in state.items()}
    pc1 = cloud(3)
    flow = np.tile(np.array([[0.2, 0.0, 1.0]], np.float32), (PRESET.n, 1))
    pc2 = pc1 + flow
    from halflow_train.train import make_step
    opt = optax.adam(1e-3)
    opt_state = opt.init(params)
    step = make_step(PRESET, opt, train_bn=True)
    losses = []
    for _ in range(8):
        params, opt_state, loss, stats, *_ = step(params, state, opt_state, pc1, pc2, flow)
        state = model.update_moving(state, stats, 0.9)
        losses.append(float(loss))
    assert losses[-1] < 0.5 * losses[0], losses
    rng = np.random.default_rng(5)
    rng.random()
    path = tmp_path / "checkpoint.npz"
    checkpoint.save(path, params, state, opt_state, 8, rng, False)
    p2, s2, o2, step2, rng2, frozen = checkpoint.load(path, opt)
    assert step2 == 8 and not frozen
    assert rng2.random() == rng.random()
    for k in params:
        np.testing.assert_array_equal(np.asarray(p2[k]), np.asarray(params[k]))
    for a, b in zip(jax.tree_util.tree_leaves(o2), jax.tree_util.tree_leaves(opt_state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # The exported file is valid project-format weights.
    out = tmp_path / "w.safetensors"
    checkpoint.export_checkpoint(path, out, PRESET.name, "test")
    from halflow_ref.weights import load_weights
    w, meta = load_weights(out)
    assert meta["network"] == "halflow" and meta["preset"] == PRESET.name


def test_augment_keeps_the_flow_consistent():
    rng = np.random.default_rng(0)
    pc1 = cloud(4, 500)
    flow = rng.normal(0, 0.5, pc1.shape).astype(np.float32)
    pair = data.Pair("t", pc1, pc1 + flow, flow)
    aug = data.augment(pair, rng, dropout=0.0)
    # Without dropout rows stay paired: PC2 row i is still where PC1 row i moved to.
    np.testing.assert_allclose(aug.pc1 + aug.flow, aug.pc2, atol=1e-4)
    # The pair was moved rigidly: distances within PC1 are unchanged.
    d0 = np.linalg.norm(pc1[1:] - pc1[:-1], axis=1)
    d1 = np.linalg.norm(aug.pc1[1:] - aug.pc1[:-1], axis=1)
    np.testing.assert_allclose(d0, d1, rtol=1e-4, atol=1e-4)


def test_mirror_turns_a_left_turn_into_a_right_one():
    # A pair whose flow is a left turn (positive yaw about net y): mirrored, it is
    # still consistent (PC1 + flow = PC2) and the rigid fit turns the other way.
    from halflow_ref.metrics import rigid_fit

    pc1 = cloud(4, 400).astype(np.float64)
    turn = data.rotation_y(np.radians(2.0))
    pair = data.Pair("t", pc1, pc1 @ turn.T, pc1 @ turn.T - pc1)
    yaws = set()
    for seed in range(8):
        aug = data.augment(pair, np.random.default_rng(seed), max_yaw=0.0, ego_yaw=0.0, ego_shift=(0, 0, 0),
                           dropout=0.0, mirror_p=0.5)
        np.testing.assert_allclose(aug.pc1 + aug.flow, aug.pc2, atol=1e-4)
        r, _ = rigid_fit(aug.pc1, aug.pc1 + aug.flow)
        yaws.add(round(float(np.degrees(np.arctan2(r[0, 2], r[0, 0]))), 3))
    assert yaws == {2.0, -2.0}, yaws


def test_sample_repeats_only_when_short():
    rng = np.random.default_rng(0)
    small = data.Pair("t", cloud(5, 100), cloud(6, 5000), np.zeros((100, 3), np.float32))
    a, b, f = data.sample(small, 1000, rng)
    assert len(a) == len(b) == len(f) == 1000
    assert len(np.unique(a, axis=0)) == 100  # every point, then repeats
    assert len(np.unique(b, axis=0)) == 1000  # enough points: no repeats


def test_sim_street_region(tmp_path):
    (tmp_path / "velodyne").mkdir()
    (tmp_path / "flow").mkdir()
    # Velodyne x forward, z up: one point ahead, one behind, one on the ground, one beyond 35 m.
    pts = np.array([[10, 1, 0, 0], [-10, 1, 0, 0], [10, 1, -1.7, 0], [40, 0, 0, 0]], np.float32)
    for k in range(2):
        pts.tofile(tmp_path / "velodyne" / f"{k:06}.bin")
    np.save(tmp_path / "flow" / "000000.npy", np.tile(np.array([[-1, 0, 0]], np.float32), (4, 1)))
    p = data.open_source(f"sim-street:{tmp_path}").load(0)
    np.testing.assert_array_equal(p.pc1, [[1, 0, 10]])  # network frame: x left, y up, z forward
    np.testing.assert_array_equal(p.flow, [[0, 0, -1]])
    with pytest.raises(ValueError, match="unknown kind"):
        data.open_source(f"lidar:{tmp_path}")


def test_hplflownet_layouts(tmp_path):
    pc1 = np.array([[1, 0, 5], [0, 1, 40], [2, 2, 10]], np.float32)
    pc2 = pc1 + np.array([0.5, 0, 1], np.float32)
    d = tmp_path / "train" / "0000000"
    d.mkdir(parents=True)
    np.save(d / "pc1.npy", pc1)
    np.save(d / "pc2.npy", pc2)
    # KITTI (HPLFlowNet): as stored, depth < 35 m on both clouds.
    k = data.open_source(f"kitti:{tmp_path}").load(0)
    np.testing.assert_array_equal(k.pc1, pc1[[0, 2]])
    np.testing.assert_allclose(k.flow, [[0.5, 0, 1]] * 2)
    # FlyingThings3D subset: HPLFlowNet's loader negates x and z.
    f = data.open_source(f"ft3d:{tmp_path}").load(0)
    flip = np.array([-1, 1, -1], np.float32)
    np.testing.assert_array_equal(f.pc1, pc1 * flip)
    np.testing.assert_allclose(f.flow, (pc2 - pc1) * flip)


def test_precomputed_layer0_neighbours_give_the_same_network():
    # The k-d tree lists replace the in-graph top-k search without changing the result.
    w = random_weights.random_weights(1)
    params, state = split(w)
    pc1, pc2 = cloud(7), cloud(8)
    nn0 = tuple(data.layer0_neighbours(pc, PRESET.n0, PRESET.k0) for pc in (pc1, pc2))
    run = jax.jit(lambda p, s, a, b, nn: model.run(p, s, a, b, PRESET, False, nn)[0]["flow_l0"])
    with_nn = run(params, state, pc1, pc2, nn0)
    without = jax.jit(lambda p, s, a, b: model.run(p, s, a, b, PRESET, False)[0]["flow_l0"])(params, state, pc1, pc2)
    np.testing.assert_allclose(np.asarray(with_nn), np.asarray(without), atol=1e-5)


def test_batched_step_is_the_mean_of_single_pair_steps():
    """--batch B: one step on B stacked pairs has the mean loss of the B pairs
    and the mean of their gradients (checked through the Adam-free SGD update)."""
    from halflow_train.train import make_step
    params, state = model.init_params(0)
    params = {k: jnp.asarray(v) for k, v in params.items()}
    state = {k: jnp.asarray(v) for k, v in state.items()}
    pairs = []
    for s in (5, 6):
        pc1 = cloud(s)
        flow = np.tile(np.array([[0.1 * s, 0.0, 0.5]], np.float32), (PRESET.n, 1))
        nn0 = tuple(data.layer0_neighbours(pc, PRESET.n0, PRESET.k0) for pc in (pc1, pc1 + flow))
        pairs.append((pc1, pc1 + flow, flow, nn0))
    opt = optax.sgd(1.0)
    single = make_step(PRESET, opt, train_bn=False)
    batched = make_step(PRESET, opt, train_bn=False, batch=2)
    outs = [single(params, state, opt.init(params), *p) for p in pairs]
    stacked = [np.stack([p[i] for p in pairs]) for i in range(3)]
    nn = (np.stack([p[3][0] for p in pairs]), np.stack([p[3][1] for p in pairs]))
    got = batched(params, state, opt.init(params), *stacked, nn)
    np.testing.assert_allclose(float(got[2]), np.mean([float(o[2]) for o in outs]), rtol=1e-5)
    name = "fc2.weight" if "fc2.weight" in params else sorted(params)[0]
    want = np.mean([np.asarray(o[0][name]) for o in outs], axis=0)
    np.testing.assert_allclose(np.asarray(got[0][name]), want, rtol=1e-4, atol=1e-6)


def test_sim_sequence_pairs_follow_the_poses(tmp_path):
    """sim-seq: for every gap, PC1 + flow lands where the poses put PC1's static
    points; moving points are dropped off the g = 1 path; g = 0 is the same scan."""
    rng = np.random.default_rng(1)
    world = rng.uniform([-30, -30, -1], [30, 30, 3], (3000, 3))
    frames = 5
    poses = []
    for k in range(frames):
        yaw = 0.02 * k
        t = np.eye(4)
        t[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        t[:3, 3] = [1.1 * k, 0.1 * k, 0.0]
        poses.append(t)
    (tmp_path / "velodyne").mkdir()
    (tmp_path / "flow").mkdir()
    np.savetxt(tmp_path / "poses.txt", np.array([p[:3].reshape(-1) for p in poses]))
    for k in range(frames):
        local = (world - poses[k][:3, 3]) @ poses[k][:3, :3]
        scan = np.concatenate([local, np.zeros((len(local), 1))], 1).astype(np.float32)
        scan.tofile(tmp_path / "velodyne" / f"{k:06d}.bin")
        if k + 1 < frames:
            nxt = (world - poses[k + 1][:3, 3]) @ poses[k + 1][:3, :3]
            flow = (nxt - local).astype(np.float32)
            flow[:100] += [0.5, 0, 0]  # 100 moving points
            np.save(tmp_path / "flow" / f"{k:06d}.npy", flow)
    src = data.SimSequence(tmp_path)
    assert len(src) == frames - 1
    seen = set()
    for i in range(len(src)):
        for _ in range(40):
            pair = src.load(i, rng)
            a, g = pair.name.split("/")[-1].split("+")
            a, g = int(a), int(g)
            seen.add(g)
            v1 = pair.pc1[:, [2, 0, 1]]  # net -> Velodyne
            moved = (v1 + pair.flow[:, [2, 0, 1]]) @ poses[a + g][:3, :3].T + poses[a + g][:3, 3]
            here = v1 @ poses[a][:3, :3].T + poses[a][:3, 3]
            err = np.linalg.norm(moved - here, axis=1)
            if g == 1:
                assert np.sum(err > 0.4) > 0  # the moving points kept, with their own flow
            else:
                assert err.max() < 1e-3, (g, err.max())
            if g == 0:
                assert np.abs(pair.flow).max() < 1e-6
    assert seen == {0, 1, -1, 2, -2}
    # --gap-p: only the gaps given a probability are drawn.
    narrow = data.SimSequence(tmp_path, gap_p=(0.5, 0.3, 0.2, 0, 0))
    gaps = {int(narrow.load(1, rng).name.split("+")[-1]) for _ in range(60)}
    assert gaps == {0, 1, -1}
    with pytest.raises(ValueError, match="gap probabilities"):
        data.SimSequence(tmp_path, gap_p=(1, 0, 0))


def test_warmup_ramps_then_decays():
    from halflow_train.train import parse_args, schedule

    a = parse_args(["run", "--data", "sim-seq:x", "--lr", "2e-4", "--decay-steps", "1000", "--warmup-steps", "100"])
    lr = schedule(a)
    assert float(lr(0)) == pytest.approx(2e-6)
    assert float(lr(49)) == pytest.approx(2e-4 * 0.5 ** 0.049 * 0.5, rel=1e-5)
    assert float(lr(1000)) == pytest.approx(1e-4, rel=1e-5)
    no_warmup = schedule(parse_args(["run", "--data", "sim-seq:x", "--lr", "2e-4", "--decay-steps", "1000"]))
    assert float(no_warmup(0)) == pytest.approx(2e-4)
    # A rate below the default floor (1e-5) is the rate asked for, not the floor.
    small = schedule(parse_args(["run", "--data", "sim-seq:x", "--lr", "6e-6", "--decay-steps", "1000"]))
    assert float(small(0)) == pytest.approx(6e-6) and float(small(5000)) == pytest.approx(6e-6)


def test_number_lists_are_parsed_or_refused_in_one_line(capsys):
    from halflow_train.train import parse_args

    a = parse_args(["run", "--data", "sim-seq:x", "--gap-p", "0.3,0.35,0.25,0.05,0.05", "--ego-shift", "1,2,3"])
    assert a.gap_p == [0.3, 0.35, 0.25, 0.05, 0.05] and a.ego_shift == [1.0, 2.0, 3.0]
    assert parse_args(["run", "--data", "sim-seq:x"]).ego_shift == [0.2, 0.05, 0.4]
    for flag in ("--gap-p", "--ego-shift", "--data-weights"):
        with pytest.raises(SystemExit) as e:
            parse_args(["run", "--data", "sim-seq:x", flag, "0.3,x"])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert flag in err[-1] and "expected comma-separated numbers" in err[-1], err


def test_a_run_from_exported_weights_keeps_their_batchnorm_statistics(tmp_path):
    # Their layers were trained against these statistics; re-estimating them on
    # trained layers changes the network (weights/HISTORY.md: 0.43 m -> 1.39 m).
    # The same run keeps a moving average of its parameters (--ema) and exports it.
    from halflow_ref.weights import load_weights, save_weights
    from halflow_train import train

    one_pair_dataset(tmp_path / "data", 11)
    w = random_weights.random_weights(3)
    init = tmp_path / "init.safetensors"
    save_weights(init, w, {"preset": PRESET.name})
    out = tmp_path / "out.safetensors"
    train.main([str(tmp_path / "run"), "--data", f"kitti:{tmp_path / 'data'}", "--preset", str(PRESET.n),
                "--steps", "1", "--freeze-bn-at", "0", "--bn-pairs", "1", "--init-weights", str(init), "--export", str(out),
                "--ema", "0.25"])
    got, _ = load_weights(out)
    stats = [k for k in w if model.is_state(k)]
    assert stats
    for k in stats:
        np.testing.assert_array_equal(got[k], w[k], err_msg=k)
    assert any(not np.array_equal(got[k], w[k]) for k in w if not model.is_state(k))  # it did train
    # One step: average = 0.25 * start + 0.75 * trained; exported by default, --raw gives the trained step.
    ckpt = tmp_path / "run" / "checkpoint.npz"
    last = {k[6:]: v for k, v in np.load(ckpt).items() if k.startswith("param/")}
    for k, v in last.items():
        np.testing.assert_allclose(got[k], 0.25 * w[k] + 0.75 * v, rtol=1e-5, atol=1e-7, err_msg=k)
    raw = tmp_path / "raw.safetensors"
    checkpoint.export_checkpoint(ckpt, raw, PRESET.name, "test", raw=True)
    for k, v in load_weights(raw)[0].items():
        np.testing.assert_array_equal(v, last[k] if k in last else w[k], err_msg=k)


def test_mean_weight_adds_each_levels_common_error():
    # Fake intermediates: level l has 8 >> l points, an FPS pick of the level above.
    rng = np.random.default_rng(5)
    gt0 = rng.normal(size=(8, 3)).astype(np.float32)
    r = {"fps.pc1.l1": np.arange(0, 8, 2), "fps.pc1.l2": np.arange(0, 4, 2), "fps.l3_flow": np.array([1])}
    shift = np.array([0.5, -0.2, 1.0], np.float32)
    noise = [rng.normal(0, 0.1, (n, 3)).astype(np.float32) for n in (8, 4, 2, 1)]
    targets = model.level_targets(r, gt0)
    for l, (g, e) in enumerate(zip(targets, noise)):
        r[f"flow_l{l}"] = g + e + shift
    plain, plain_terms = model.multiscale_loss(r, gt0)
    both, terms = model.multiscale_loss(r, gt0, mean_weight=2.0)
    for t0, t, e in zip(plain_terms, terms, noise):
        d = e + shift
        np.testing.assert_allclose(float(t0), np.mean(np.sum(d ** 2, 1)) / 2, rtol=1e-5)
        np.testing.assert_allclose(float(t) - float(t0), 2.0 * np.sum(d.mean(0) ** 2) / 2, rtol=1e-5)
    assert float(both) > float(plain)
    # A flow off by noise alone (no common part) costs little more.
    for l, (g, e) in enumerate(zip(targets, noise)):
        r[f"flow_l{l}"] = g + (e - e.mean(0))
    np.testing.assert_allclose(float(model.multiscale_loss(r, gt0, 2.0)[0]), float(model.multiscale_loss(r, gt0)[0]), rtol=1e-5)


def test_norm_loss_is_the_papers_mean_error_norm():
    rng = np.random.default_rng(6)
    gt0 = rng.normal(size=(8, 3)).astype(np.float32)
    r = {"fps.pc1.l1": np.arange(0, 8, 2), "fps.pc1.l2": np.arange(0, 4, 2), "fps.l3_flow": np.array([1])}
    errors = [rng.normal(0, 0.3, (n, 3)).astype(np.float32) for n in (8, 4, 2, 1)]
    for l, (g, e) in enumerate(zip(model.level_targets(r, gt0), errors)):
        r[f"flow_l{l}"] = g + e
    total, terms = model.multiscale_loss(r, gt0, kind="norm")
    for t, e in zip(terms, errors):  # mean |error| per level, within the smoothing
        np.testing.assert_allclose(float(t), np.mean(np.linalg.norm(e, axis=1)), atol=1e-3)
    expect = sum(w * np.mean(np.linalg.norm(e, axis=1)) for w, e in zip(model.LEVEL_WEIGHTS, errors))
    np.testing.assert_allclose(float(total), expect, atol=1e-2)
    # The pull on a point does not fade with its error as the squared loss's does.
    d = jnp.array([[0.05, 0.0, 0.0], [1.0, 0.0, 0.0]])
    g_norm = jax.grad(lambda x: model.point_loss(x, "norm").sum())(d)[:, 0]
    g_sq = jax.grad(lambda x: model.point_loss(x, "squared").sum())(d)[:, 0]
    np.testing.assert_allclose(np.asarray(g_norm), [1.0, 1.0], atol=1e-3)
    np.testing.assert_allclose(np.asarray(g_sq), [0.05, 1.0], rtol=1e-5)
    with pytest.raises(ValueError, match="unknown loss"):
        model.point_loss(d, "l1")


def test_validation_reports_the_rigid_fits_rotation_and_translation_error():
    # A prediction that is the truth turned by 1.5 degrees about the up axis (net y)
    # and shifted 0.2 m: the fits differ by exactly that; EPE3D alone would not say so.
    from types import SimpleNamespace

    from halflow_ref.metrics import fit_errors
    from halflow_train.train import validate

    rng = np.random.default_rng(5)
    pc1 = rng.uniform(-20, 20, (64, 3))
    gt = np.tile([0.0, 0.0, -0.8], (64, 1))
    a = np.radians(1.5)
    turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    pred = (pc1 + gt) @ turn.T + [0.2, 0, 0] - pc1
    rot, shift = fit_errors(pc1, gt, gt)
    assert rot < 1e-6 and shift < 1e-9
    rot, _ = fit_errors(pc1, pred, gt)
    assert abs(rot - 1.5) < 1e-6
    _, shift = fit_errors(pc1, gt + [0.2, 0, 0], gt)
    assert abs(shift - 0.2) < 1e-9
    out = validate(None, None, lambda p, s, a, b: pred, {"v": [(pc1, pc1, gt)]}, SimpleNamespace(n0=64))["v"]
    assert abs(out["fit_rot_err_deg"] - 1.5) < 1e-6 and out["epe3d"] > 0


def test_fit_weight_charges_the_rigid_part_of_the_error():
    # affine_part keeps a turned-and-shifted error field whole and leaves little of
    # point noise; the fit term adds fit_weight * point_loss(affine part) per point.
    rng = np.random.default_rng(9)
    x = jnp.asarray(rng.uniform(-20, 20, (256, 3)))
    turn = jnp.asarray([[0.0, 0.0, 0.02], [0.0, 0.0, 0.0], [-0.02, 0.0, 0.0]])  # ~1.1 degrees about y
    rigid = x @ turn.T + jnp.asarray([0.1, 0.0, -0.2])
    np.testing.assert_allclose(model.affine_part(x, rigid), rigid, atol=1e-4)
    noise = jnp.asarray(rng.normal(0, 0.1, (256, 3)))
    assert float(jnp.mean(jnp.square(model.affine_part(x, noise)))) < 0.05 * float(jnp.mean(jnp.square(noise)))
    levels = {f"flow_l{l}": None for l in range(4)}
    r = {"fps.pc1.l1": jnp.arange(128), "fps.pc1.l2": jnp.arange(64), "fps.l3_flow": jnp.arange(16)}
    gt = jnp.zeros((256, 3))
    for l, n in enumerate((256, 128, 64, 16)):
        levels[f"flow_l{l}"] = rigid[:n]
    r.update(levels)
    base, _ = model.multiscale_loss(r, gt, kind="norm")
    with_fit, terms = model.multiscale_loss(r, gt, kind="norm", fit_weight=2.0, xyz0=x)
    extra = sum(w * 2.0 * float(jnp.mean(model.point_loss(rigid[:n], "norm")))
                for w, n in zip(model.LEVEL_WEIGHTS, (256, 128, 64, 16)))
    np.testing.assert_allclose(float(with_fit) - float(base), extra, rtol=1e-3)


def test_a_spent_time_budget_validates_what_it_stops_at(tmp_path):
    # The weights at a budget's end are the ones exported and measured; a signal
    # stops at once instead.
    import json

    from halflow_train import train

    src = f"kitti:{one_pair_dataset(tmp_path / 'data', 12)}"
    assert train.main([str(tmp_path / "run"), "--data", src, "--val", src, "--val-pairs", "1", "--preset", str(PRESET.n),
                       "--steps", "5", "--val-every", "1000", "--time-budget", "1e-9"]) == 0
    records = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    ends = [r for r in records if r.get("budget_end")]
    assert len(ends) == 1 and ends[0]["step"] < 5, records
    assert set(ends[0]["val"]["kitti:data"]) >= {"epe3d", "acc3d_relax", "mean_err"}
