"""Mean Map Entropy and Mean Plane Variance with NumPy and SciPy's cKDTree, the peer of
`sylva bench assess`'s entropy phase (docs/assess.md): the same cloud, the same definitions
(SPEC §12.2: neighbours within 0.3 m, the point included, at least 15; the covariance normalised
by the count; entropy ½ ln det(2πe Σ); plane variance its smallest eigenvalue), vectorised in
batches of 4,000 points, every core used (workers=-1).

    python scripts/mme_peer.py SCANS_DIR POSES.tum [MAX_RANGE]

SCANS_DIR holds `simulate --scans --scan-format npy` scans (sensor frame, organized; a beam
without return at the origin) and POSES.tum their sensor poses, by order. Prints one JSON line:
points, seconds (the tree and the per-point statistics), mme, mpv.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

scans = sorted(Path(sys.argv[1]).glob("*.npy"))
poses = [list(map(float, l.split())) for l in Path(sys.argv[2]).read_text().splitlines() if l and not l.startswith("#")]
max_range = float(sys.argv[3]) if len(sys.argv) > 3 else 20.0
assert len(scans) == len(poses), "as many scans as poses"
cloud = []
for f, p in zip(scans, poses):
    pts = np.load(f).reshape(-1, 3).astype(np.float64)
    pts = pts[np.any(pts != 0, axis=1) & np.all(np.isfinite(pts), axis=1)]
    pts = pts[np.linalg.norm(pts, axis=1) <= max_range]
    r = Rotation.from_quat(p[4:8])
    cloud.append((r.apply(pts) + np.array(p[1:4])).astype(np.float32))
cloud = np.concatenate(cloud).astype(np.float64)

t0 = time.perf_counter()
tree = cKDTree(cloud)
ent, pv = [], []
for s in range(0, len(cloud), 4000):
    batch = cloud[s : s + 4000]
    nbrs = tree.query_ball_point(batch, r=0.3, workers=-1, return_sorted=False)
    counts = np.fromiter((len(n) for n in nbrs), dtype=np.int64, count=len(nbrs))
    keep = counts >= 15
    if not keep.any():
        continue
    idx = np.concatenate([np.asarray(n) for n, k in zip(nbrs, keep) if k])
    c = counts[keep]
    starts = np.concatenate([[0], np.cumsum(c)[:-1]])
    q = cloud[idx] - np.repeat(batch[keep], c, axis=0)  # offsets from the point, as PCL's search
    m = np.add.reduceat(q, starts, axis=0) / c[:, None]
    outer = np.add.reduceat(q[:, :, None] * q[:, None, :], starts, axis=0) / c[:, None, None]
    cov = outer - m[:, :, None] * m[:, None, :]
    det = np.linalg.det(2 * np.pi * np.e * cov)
    ent.append(0.5 * np.log(det[det > 0]))
    pv.append(np.linalg.eigvalsh(cov)[:, 0])
seconds = time.perf_counter() - t0
ent, pv = np.concatenate(ent), np.concatenate(pv)
print(json.dumps({"points": len(cloud), "seconds": seconds, "mme": float(ent.mean()), "mpv": float(pv.mean())}))
