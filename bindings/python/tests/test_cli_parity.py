"""The binding gives the CLI's bytes: scan_flow vs `halflow flow -o x.npy`, flow vs `--sampled`, Odometry vs odometry."""

import shutil

import numpy as np
import pytest
from conftest import KITTI, same_bits, velo_to_net

import halflow


def test_scan_flow_is_bit_identical_to_the_cli_on_the_kitti_pair(engine, cli_kitti_flow, kitti_pair):
    expected = cli_kitti_flow
    got = engine.scan_flow(*kitti_pair, seed=0)
    assert got.shape == (len(kitti_pair[0]), 3) and got.dtype == np.float32
    assert same_bits(got, expected)
    assert np.isfinite(got).all(), "refined (the default): every point gets flow"
    net = engine.scan_flow(*kitti_pair, seed=0, refine=False)
    outside = np.isnan(net[:, 0])
    assert outside.any() and (~outside).sum() >= engine.n0, "network alone: NaN outside the region, flow inside"


def test_scan_flow_details_give_the_labels_and_the_ego_motion(engine, cli, kitti_pair, tmp_path):
    out = engine.scan_flow_details(*kitti_pair, seed=0)
    cli("flow", KITTI / "000000.bin", KITTI / "000001.bin", "-o", tmp_path / "f.npy")
    assert same_bits(out["flow"], np.load(tmp_path / "f.npy"))
    labels = out["labels"]
    assert labels.dtype == np.uint8 and labels.shape == (len(kitti_pair[0]),)
    assert (labels == np.load(tmp_path / "f.labels.npy")).all()
    ego = np.array(out["summary"]["ego_motion"])
    assert ego.shape == (4, 4) and abs(ego[0, 3] + 0.69) < 0.03, "0.69 m forward: static points come closer"
    assert out["summary"]["labels"]["static"] == int((labels == 0).sum())
    off = engine.scan_flow_details(*kitti_pair, seed=0, refine=False)
    assert off["labels"] is None and off["summary"] is None


def test_scan_flow_options_and_non_finite_rows_match_the_cli(engine, cli, kitti_pair, tmp_path):
    pc1 = kitti_pair[0].copy()
    pc1[[5, 700, 9000]] = [np.nan, 0, 0]  # dropped rows: NaN in the output, row order kept
    pc1[42, 2] = np.inf
    np.save(tmp_path / "pc1.npy", pc1)
    out = tmp_path / "cli.npy"
    cli("flow", tmp_path / "pc1.npy", KITTI / "000001.bin", "--frame", "velodyne", "--seed", "7", "--passes", "2",
        "--max-radius", "25", "--keep-ground", "-o", out)
    region = halflow.Region(max_radius=25.0, keep_ground=True)
    with pytest.warns(UserWarning, match="pc1: dropped 4 of 124668 points with non-finite coordinates"):
        got = engine.scan_flow(pc1, kitti_pair[1], frame="velodyne", region=region, passes=2, seed=7)
    assert same_bits(got, np.load(out))
    assert np.isnan(got[[5, 42, 700, 9000]]).all()


def test_an_automatic_ground_height_matches_the_cli(engine, cli, kitti_pair, tmp_path):
    # The KITTI pair raised 1.2 m: a LiDAR half a metre up, whose ground the default keeps.
    raised = [np.ascontiguousarray(p) for p in kitti_pair]
    for p in raised:
        p[:, 2] += 1.2
    for name, p in zip("ab", raised):
        np.save(tmp_path / f"{name}.npy", p)
    out = tmp_path / "cli.npy"
    cli("flow", tmp_path / "a.npy", tmp_path / "b.npy", "--frame", "velodyne", "--ground-height", "auto",
        "--refine", "off", "-o", out)
    region = halflow.Region(ground_height="auto")
    assert region.ground_height == "auto" and "ground_height='auto'" in repr(region)
    got = engine.scan_flow(*raised, region=region, refine=False)
    assert same_bits(got, np.load(out))
    default = engine.scan_flow(*raised, refine=False)
    assert (~np.isnan(got[:, 0])).sum() < (~np.isnan(default[:, 0])).sum(), "auto drops the ground the default keeps"


def test_flow_equals_the_cli_sampled_points_in_the_network_frame(engine, cli, kitti_pair, tmp_path):
    pc1, pc2 = (velo_to_net(p) for p in kitti_pair)
    np.save(tmp_path / "a.npy", pc1)
    np.save(tmp_path / "b.npy", pc2)
    out = tmp_path / "sampled.npy"
    cli("flow", tmp_path / "a.npy", tmp_path / "b.npy", "--frame", "net", "--no-region", "--sampled", "--seed", "3", "-o", out)
    rows = np.load(out)  # x, y, z, fx, fy, fz per sampled point
    # float64 input (exactly the float32 values) takes the converting path and must give the same bits.
    r = engine.flow(pc1.astype(np.float64), pc2.astype(np.float64), seed=3)
    assert r.flow.shape == (engine.n0, 3) and r.rows.shape == (engine.n0,)
    assert same_bits(r.flow, rows[:, 3:]) and same_bits(pc1[r.rows], rows[:, :3])
    np.testing.assert_allclose(r.points, pc1[r.rows], atol=1e-4)  # the engine's are re-centred: round-off only


def test_odometry_poses_equal_the_cli_pose_file(engine, cli, tmp_path):
    seq = tmp_path / "seq"
    seq.mkdir()
    scans = [KITTI / f"00000{i}.bin" for i in range(3)]
    for s in scans:
        shutil.copy(s, seq / s.name)
    cli("odometry", seq, "--calib", KITTI / "calib.txt", "-o", tmp_path / "poses.txt")
    expected = np.loadtxt(tmp_path / "poses.txt").reshape(-1, 3, 4)  # %.16e: exact round trip
    odo = halflow.Odometry(engine, calib=KITTI / "calib.txt")
    pushed = [odo.push(halflow.read_cloud(s)) for s in scans]
    assert len(odo) == 3 and same_bits(np.stack(pushed), expected) and same_bits(odo.poses, expected)
    assert same_bits(pushed[0], np.eye(4)[:3]), "first pose: identity"
    assert np.linalg.norm(expected[-1][:, 3]) > 0.1, "the car moves"
