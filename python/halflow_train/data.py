"""Training pairs: PC1, PC2 and PC1's ground-truth flow, in the network frame
(x left, y up, z forward), cut to the region the engine feeds the network.

Sources (`--data KIND:DIR`, several allowed):
- `sim-street:DIR`  `halflow simulate DIR` (LiDAR mode): velodyne/%06d.bin +
                    flow/%06d.npy, pair (k, k+1), Velodyne frame; cut like
                    `halflow flow` cuts LiDAR scans (scan_flow::Region::LIDAR:
                    0 < depth < 35 m, ground removed at net y < -1.35 m).
- `sim-flying:DIR`  `halflow simulate DIR --mode flying`: */pc1.npy, pc2.npy,
                    flow.npy, network frame, depth < 35 m.
- `ft3d:DIR`        HPLFlowNet-processed FlyingThings3D
                    (FlyingThings3D_subset_processed_35m/train): */pc1.npy,
                    pc2.npy, rows corresponding, flow = pc2 - pc1. HPLFlowNet's
                    loader negates x and z of this subset; so do we.
- `kitti:DIR`       HPLFlowNet-processed KITTI (KITTI_processed_occ_final):
                    */pc1.npy, pc2.npy, flow = pc2 - pc1, ground already
                    removed; cut to depth < 35 m.
"""
from pathlib import Path

import numpy as np

from halflow_ref.lidar import LIDAR_MAX_DEPTH, lidar_region, read_velodyne, velodyne_to_net


def depth_region(p):
    return p[:, 2] < LIDAR_MAX_DEPTH


class Pair:
    __slots__ = ("name", "pc1", "pc2", "flow")

    def __init__(self, name, pc1, pc2, flow):
        self.name, self.pc1, self.pc2, self.flow = name, pc1, pc2, flow


class SimStreet:
    """Consecutive scans of a simulated LiDAR sequence."""
    kind = "sim-street"

    def __init__(self, root):
        self.root = Path(root)
        scans = sorted((self.root / "velodyne").glob("*.bin"))
        if not scans:
            raise ValueError(f"{self.root}: no velodyne/*.bin (not `halflow simulate` street output)")
        self.items = [(a, b, self.root / "flow" / f"{a.stem}.npy") for a, b in zip(scans, scans[1:])
                      if int(b.stem) == int(a.stem) + 1 and (self.root / "flow" / f"{a.stem}.npy").is_file()]
        if not self.items:
            raise ValueError(f"{self.root}: no pair k, k+1 with flow/k.npy")

    def __len__(self):
        return len(self.items)

    def load(self, i):
        a, b, f = self.items[i]
        pc1, pc2, flow = velodyne_to_net(read_velodyne(a)), velodyne_to_net(read_velodyne(b)), velodyne_to_net(np.load(f))
        if len(flow) != len(pc1):
            raise ValueError(f"{f}: {len(flow)} rows but {a} has {len(pc1)} points")
        m1, m2 = lidar_region(pc1), lidar_region(pc2)
        return Pair(f"{self.root.name}/{a.stem}", pc1[m1], pc2[m2], flow[m1])


class PairFolders:
    """Folders holding pc1.npy + pc2.npy (+ flow.npy for the simulator)."""

    def __init__(self, root, kind):
        self.root, self.kind = Path(root), kind
        self.items = sorted(p.parent for p in self.root.rglob("pc1.npy") if (p.parent / "pc2.npy").is_file())
        if not self.items:
            raise ValueError(f"{self.root}: no */pc1.npy + pc2.npy pairs")

    def __len__(self):
        return len(self.items)

    def load(self, i):
        d = self.items[i]
        pc1 = np.load(d / "pc1.npy")[:, :3].astype(np.float32)
        pc2 = np.load(d / "pc2.npy")[:, :3].astype(np.float32)
        if self.kind == "sim-flying":
            flow = np.load(d / "flow.npy")[:, :3].astype(np.float32)
            if len(flow) != len(pc1):
                raise ValueError(f"{d}: flow.npy has {len(flow)} rows, pc1.npy {len(pc1)}")
            m1, m2 = depth_region(pc1), depth_region(pc2)
            return Pair(f"{self.root.name}/{d.name}", pc1[m1], pc2[m2], flow[m1])
        if len(pc1) != len(pc2):
            raise ValueError(f"{d}: pc1.npy has {len(pc1)} rows, pc2.npy {len(pc2)} (HPLFlowNet rows correspond)")
        if self.kind == "ft3d":
            flip = np.array([-1, 1, -1], np.float32)
            pc1, pc2 = pc1 * flip, pc2 * flip
        m = depth_region(pc1) & depth_region(pc2)  # HPLFlowNet's near mask, on both
        return Pair(f"{self.root.name}/{d.name}", pc1[m], pc2[m], (pc2 - pc1)[m])


def open_source(spec):
    """`KIND:DIR` -> a dataset with len() and load(i)."""
    kind, sep, path = spec.partition(":")
    if not sep:
        raise ValueError(f"--data {spec!r}: expected KIND:DIR with KIND sim-street, sim-flying, ft3d or kitti")
    if not Path(path).is_dir():
        raise ValueError(f"{path}: not a directory")
    if kind == "sim-street":
        return SimStreet(path)
    if kind in ("sim-flying", "ft3d", "kitti"):
        return PairFolders(path, kind)
    raise ValueError(f"--data {spec!r}: unknown kind {kind!r} (sim-street, sim-flying, ft3d, kitti)")


def rotation_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float32)


def augment(pair, rng, max_yaw=np.radians(15), ego_yaw=np.radians(2), ego_shift=(0.2, 0.05, 0.4), dropout=0.1):
    """Random rotation of the whole pair about the up axis, a small extra rigid
    motion of PC2 (new ego-motion: the flow follows), and point dropout."""
    r = rotation_y(rng.uniform(-max_yaw, max_yaw))
    pc1, pc2, flow = pair.pc1 @ r.T, pair.pc2 @ r.T, pair.flow @ r.T
    e = rotation_y(rng.uniform(-ego_yaw, ego_yaw))
    t = (rng.uniform(-1, 1, 3) * np.asarray(ego_shift)).astype(np.float32)
    pc2 = pc2 @ e.T + t
    flow = (pc1 + flow) @ e.T + t - pc1
    keep1 = rng.random(len(pc1)) >= rng.uniform(0, dropout)
    keep2 = rng.random(len(pc2)) >= rng.uniform(0, dropout)
    return Pair(pair.name, pc1[keep1], pc2[keep2], flow[keep1])


def sample(pair, n, rng):
    """n points per cloud (without repeats when the cloud has enough), random
    order: the first n/4 are the layer-0 centres."""
    def pick(m):
        if m >= n:
            return rng.permutation(m)[:n]
        return rng.permutation(np.concatenate([np.arange(m), rng.integers(0, m, n - m)]))
    i1, i2 = pick(len(pair.pc1)), pick(len(pair.pc2))
    return pair.pc1[i1].astype(np.float32), pair.pc2[i2].astype(np.float32), pair.flow[i1].astype(np.float32)


def layer0_neighbours(pc, n0, k):
    """Indices (n0, k) of the k nearest points of `pc` to each of its first n0
    points, nearest first (what the network's layer 0 searches)."""
    from scipy.spatial import cKDTree
    return cKDTree(pc).query(pc[:n0], k)[1].astype(np.int32)


class Mixture:
    """Draws pairs from several sources with given probabilities."""

    def __init__(self, sources, weights=None):
        self.sources = sources
        w = np.ones(len(sources)) if weights is None else np.asarray(weights, float)
        self.p = w / w.sum()

    def draw(self, rng):
        s = self.sources[rng.choice(len(self.sources), p=self.p)]
        return s.load(int(rng.integers(len(s))))
