"""Scene-flow metrics of the paper (section V-A, NETWORK.md "Metrics")."""
import numpy as np

# FlyingThings3D camera (network frame: x left, y up, z forward).
FT3D_F = -1050.0
FT3D_CX = 479.5
FT3D_CY = 269.5


def project(xyz, f=FT3D_F, cx=FT3D_CX, cy=FT3D_CY):
    """u = (x f + cx z) / z, v = (-y f + cy z) / z."""
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    return np.stack([(x * f + cx * z) / z, (-y * f + cy * z) / z], axis=1)


def scene_flow_metrics(pc1, pred, gt, f=FT3D_F, cx=FT3D_CX, cy=FT3D_CY):
    """dict EPE3D, Acc3DS, Acc3DR, Outliers3D, EPE2D, Acc2D for flows at pc1."""
    pc1, pred, gt = (np.asarray(a, np.float64) for a in (pc1, pred, gt))
    e = np.linalg.norm(pred - gt, axis=1)
    uv1 = project(pc1, f, cx, cy)
    e2 = np.linalg.norm(project(pc1 + pred, f, cx, cy) - project(pc1 + gt, f, cx, cy), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):  # zero gt flow: ratio inf/nan, never "accurate"
        r = e / np.linalg.norm(gt, axis=1)
        r2 = e2 / np.linalg.norm(project(pc1 + gt, f, cx, cy) - uv1, axis=1)
    return {
        "EPE3D": e.mean(),
        "Acc3DS": np.mean((e < 0.05) | (r < 0.05)),
        "Acc3DR": np.mean((e < 0.1) | (r < 0.1)),
        "Outliers3D": np.mean((e > 0.3) | (r > 0.1)),
        "EPE2D": e2.mean(),
        "Acc2D": np.mean((e2 < 3.0) | (r2 < 0.05)),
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
