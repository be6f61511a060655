"""Scene-flow metrics of the paper (section V-A, NETWORK.md "Metrics")."""
import numpy as np

# FlyingThings3D camera (network frame: x left, y up, z forward).
FT3D_F = -1050.0
FT3D_CX = 479.5
FT3D_CY = 269.5
FT3D_IMAGE = (960.0, 540.0)


def project(xyz, f=FT3D_F, cx=FT3D_CX, cy=FT3D_CY):
    """u = (x f + cx z) / z, v = (-y f + cy z) / z."""
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    return np.stack([(x * f + cx * z) / z, (-y * f + cy * z) / z], axis=1)


def scene_flow_metrics(pc1, pred, gt, f=FT3D_F, cx=FT3D_CX, cy=FT3D_CY, image=FT3D_IMAGE):
    """dict EPE3D, Acc3DS, Acc3DR, Outliers3D, EPE2D, Acc2D for flows at pc1. The 2-D
    metrics count, as the engine's (src/eval/metrics.rs), the points whose pc1 lands in
    the `image` (width, height; one pixel of slack) with pc1, pc1 + gt and pc1 + pred in
    front of the camera: a LiDAR sweep's points beside the sensor project far out."""
    pc1, pred, gt = (np.asarray(a, np.float64) for a in (pc1, pred, gt))
    e = np.linalg.norm(pred - gt, axis=1)
    ends = (pc1, pc1 + gt, pc1 + pred)
    with np.errstate(divide="ignore", invalid="ignore"):  # z = 0: masked out below
        uv1, uvg, uvp = (project(p, f, cx, cy) for p in ends)
    seen = np.logical_and.reduce([p[:, 2] > 0 for p in ends])
    seen &= (uv1[:, 0] >= -1) & (uv1[:, 0] <= image[0]) & (uv1[:, 1] >= -1) & (uv1[:, 1] <= image[1])
    e2 = np.linalg.norm(uvp[seen] - uvg[seen], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):  # zero gt flow: ratio inf/nan, never "accurate"
        r = e / np.linalg.norm(gt, axis=1)
        r2 = e2 / np.linalg.norm(uvg[seen] - uv1[seen], axis=1)
    return {
        "EPE3D": e.mean(),
        "Acc3DS": np.mean((e < 0.05) | (r < 0.05)),
        "Acc3DR": np.mean((e < 0.1) | (r < 0.1)),
        "Outliers3D": np.mean((e > 0.3) | (r > 0.1)),
        "EPE2D": e2.mean() if e2.size else np.nan,
        "Acc2D": np.mean((e2 < 3.0) | (r2 < 0.05)) if e2.size else np.nan,
    }


def rigid_fit(p, q):
    """The rigid motion (R, t) minimising sum |R p + t - q|^2 (Kabsch, a proper rotation)."""
    cp, cq = p.mean(0), q.mean(0)
    u, _, vt = np.linalg.svd((p - cp).T @ (q - cq))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cq - r @ cp


def fit_errors(pc1, pred, gt):
    """Rotation angle (degrees) and translation distance (m) between the rigid fits
    of pc1 -> pc1 + pred and pc1 -> pc1 + gt: the error odometry takes from a pair.
    Its rotation error grows with the points' distance, which per-point EPE3D
    and the mean flow barely weigh."""
    p = np.asarray(pc1, np.float64)
    rp, tp = rigid_fit(p, p + pred)
    rg, tg = rigid_fit(p, p + gt)
    cos = np.clip((np.trace(rp.T @ rg) - 1) / 2, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos))), float(np.linalg.norm(tp - tg))
