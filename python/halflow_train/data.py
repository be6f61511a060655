"""Training pairs: PC1, PC2 and PC1's ground-truth flow, in the network frame
(x left, y up, z forward), cut to the region the engine feeds the network.

Sources (`--data KIND:DIR`, several allowed):
- `sim-street:DIR`  `halflow simulate DIR` (LiDAR mode): velodyne/%06d.bin +
                    flow/%06d.npy, pair (k, k+1), Velodyne frame; cut like
                    `halflow flow` cuts LiDAR scans (scan_flow::Region::LIDAR:
                    0 < depth < 35 m, ground removed at net y < -1.35 m).
- `sim-seq:DIR`     the same `halflow simulate` output, as a sequence: pairs
                    (a, a+g) at random frame gaps g (0, +-1, +-2: the same scan
                    twice, reversed pairs, longer steps), flow from poses.txt
                    (points of moving objects, found from flow/a.npy, dropped
                    from PC1 for g != 1; g = 1 uses flow/a.npy as is). For g = 0
                    PC2 is the scan with 2 cm noise (resampled by `sample`).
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


def read_kitti_poses(path):
    """(F, 4, 4) float64 from KITTI 12-number rows."""
    rows = np.loadtxt(path, dtype=np.float64, ndmin=2)
    if rows.shape[1] != 12:
        raise ValueError(f"{path}: {rows.shape[1]} numbers per row, expected 12")
    t = np.tile(np.eye(4), (len(rows), 1, 1))
    t[:, :3, :] = rows.reshape(-1, 3, 4)
    return t


class SimSequence:
    """Pairs of a simulated LiDAR sequence at random frame gaps, so the motion
    between PC1 and PC2 is not the typical forward step of the training
    streets: the network must match the clouds to know it."""
    kind = "sim-seq"
    GAPS = (0, 1, -1, 2, -2)
    GAP_P = (0.25, 0.35, 0.2, 0.1, 0.1)
    MOVING = 0.01  # m: a point whose k -> k+1 flow differs more from the ego-motion moves

    def __init__(self, root, gap_p=None):
        self.root = Path(root)
        if gap_p is not None:
            if len(gap_p) != len(self.GAPS) or min(gap_p) < 0 or sum(gap_p) <= 0:
                raise ValueError(f"gap probabilities {gap_p}: expected {len(self.GAPS)} values >= 0 "
                                 f"(for gaps {self.GAPS}) with a positive sum")
            self.GAP_P = tuple(gap_p)
        self.scans = sorted((self.root / "velodyne").glob("*.bin"))
        if len(self.scans) < 3:
            raise ValueError(f"{self.root}: fewer than 3 velodyne/*.bin (not `halflow simulate` street output)")
        self.poses = read_kitti_poses(self.root / "poses.txt")
        if len(self.poses) != len(self.scans):
            raise ValueError(f"{self.root}/poses.txt: {len(self.poses)} poses for {len(self.scans)} scans")
        # PC1 needs flow/a.npy (to find its moving points): every frame but the last.
        self.first = [a for a in range(len(self.scans) - 1) if (self.root / "flow" / f"{self.scans[a].stem}.npy").is_file()]

    def __len__(self):
        return len(self.first)

    def rigid_flow(self, a, b, p):
        """Velodyne-frame flow of static points p of scan a to scan b."""
        rel = np.linalg.inv(self.poses[b]) @ self.poses[a]
        q = p.astype(np.float64) @ rel[:3, :3].T + rel[:3, 3]
        return (q - p).astype(np.float32)

    def load(self, i, rng=None):
        """Pair i: (a, a + g) with g drawn from GAPS (rng; default: seeded by i)."""
        rng = rng if rng is not None else np.random.default_rng(1_000_003 + i)
        a = self.first[i]
        choices = [(g, p) for g, p in zip(self.GAPS, self.GAP_P) if 0 <= a + g < len(self.scans)]
        gaps, p = zip(*choices)
        g = int(rng.choice(gaps, p=np.asarray(p) / sum(p)))
        b = a + g
        v1 = read_velodyne(self.scans[a])
        f1 = np.load(self.root / "flow" / f"{self.scans[a].stem}.npy")
        if len(f1) != len(v1):
            raise ValueError(f"{self.root}/flow/{self.scans[a].stem}.npy: {len(f1)} rows, scan has {len(v1)}")
        if g == 1:
            v2, flow = read_velodyne(self.scans[b]), f1
        else:
            static = np.linalg.norm(f1 - self.rigid_flow(a, a + 1, v1), axis=1) < self.MOVING
            v1 = v1[static]
            flow = self.rigid_flow(a, b, v1)
            if g == 0:
                v2 = v1 + rng.normal(0, 0.02, v1.shape).astype(np.float32)
            else:
                v2 = read_velodyne(self.scans[b])
        pc1, pc2, flow = velodyne_to_net(v1), velodyne_to_net(v2), velodyne_to_net(flow)
        m1, m2 = lidar_region(pc1), lidar_region(pc2)
        return Pair(f"{self.root.name}/{self.scans[a].stem}+{g}", pc1[m1], pc2[m2], flow[m1])


def open_source(spec, gap_p=None):
    """`KIND:DIR` -> a dataset with len() and load(i); `gap_p`: sim-seq's
    frame-gap probabilities (SimSequence.GAPS order; default GAP_P)."""
    kind, sep, path = spec.partition(":")
    if not sep:
        raise ValueError(f"--data {spec!r}: expected KIND:DIR with KIND sim-street, sim-seq, sim-flying, ft3d or kitti")
    if not Path(path).is_dir():
        raise ValueError(f"{path}: not a directory")
    if kind == "sim-street":
        return SimStreet(path)
    if kind == "sim-seq":
        return SimSequence(path, gap_p)
    if kind in ("sim-flying", "ft3d", "kitti"):
        return PairFolders(path, kind)
    raise ValueError(f"--data {spec!r}: unknown kind {kind!r} (sim-street, sim-seq, sim-flying, ft3d, kitti)")


def rotation_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float32)


MAX_YAW, EGO_YAW = np.radians(15), np.radians(2)


def augment(pair, rng, max_yaw=MAX_YAW, ego_yaw=EGO_YAW, ego_shift=(0.2, 0.05, 0.4), dropout=0.1, still_p=0.0,
            mirror_p=0.0):
    """Random rotation of the whole pair about the up axis, with probability
    `mirror_p` its mirror image left to right (net x -> -x: a left turn becomes a
    right one; the simulated streets drive on one side, which a network can learn
    as a turn), an extra rigid motion of PC2 (new ego-motion: the flow follows;
    none with probability `still_p`), and point dropout."""
    r = rotation_y(rng.uniform(-max_yaw, max_yaw))
    if mirror_p and rng.random() < mirror_p:
        r = r @ np.diag([-1.0, 1.0, 1.0])
    pc1, pc2, flow = pair.pc1 @ r.T, pair.pc2 @ r.T, pair.flow @ r.T
    still = rng.random() < still_p
    e = rotation_y(0.0 if still else rng.uniform(-ego_yaw, ego_yaw))
    t = (np.zeros(3) if still else rng.uniform(-1, 1, 3) * np.asarray(ego_shift)).astype(np.float32)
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
        i = int(rng.integers(len(s)))
        return s.load(i, rng) if isinstance(s, SimSequence) else s.load(i)
