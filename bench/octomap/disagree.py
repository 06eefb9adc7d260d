"""Explain the voxels where sylva and OctoMap disagree: python3 disagree.py DIR
(DIR: a folder kept by `KEEP=1 bash bench/octomap/compare.sh`).

For each disagreeing voxel: the largest length (m) over which any ray's segment crosses the
voxel box, computed in float64 on the float32 inputs (negative: how far the nearest ray misses
it), and whether some point's end voxel is assigned differently by the two mappers (sylva:
float32 floor((p - origin) / res); OctoMap: float64 floor(p / res))."""
import json, sys, numpy as np

d = sys.argv[1]
m = json.load(open(f"{d}/s.json"))
res, shape = m["res"], m["shape"]
org = np.array(m["origin"], np.float64)
state = lambda a: np.where(a == 0.5, 2, np.where(a < 0.5, 0, 1))
ss, so = state(np.load(f"{d}/s.npy")), state(np.load(f"{d}/o.npy"))
origins = np.load(f"{d}/sim/scans/origins.npy")
scans = [np.load(f"{d}/sim/scans/scan_{k:05d}.npy") for k in range(len(origins))]
P = np.concatenate(scans).astype(np.float64)
O = np.concatenate([np.repeat(origins[k][None], len(s), 0) for k, s in enumerate(scans)]).astype(np.float64)
D, L = P - O, np.linalg.norm(P - O, axis=1)

P32 = np.concatenate(scans)
cell_s = np.floor((P32 - np.float32(org)) / np.float32(res)).astype(np.int64)
cell_o = np.floor(P * (1.0 / res)).astype(np.int64) - np.round(org / res).astype(np.int64)
moved = (cell_s != cell_o).any(1)
end_cells = {tuple(c) for c in np.concatenate([cell_s[moved], cell_o[moved]])}
print(f"points whose end voxel differs: {moved.sum()} of {len(P)}")

names = ["free", "occupied", "unknown"]
summary = {}
for c in np.argwhere(ss != so):
    c = tuple(int(v) for v in c)
    lo = org + np.array(c) * res
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (lo - O) / D, (lo + res - O) / D
        inside = (O >= lo) & (O < lo + res)
        t0 = np.where(D != 0, np.minimum(ta, tb), np.where(inside, -np.inf, np.inf)).max(1).clip(0, None)
        t1 = np.where(D != 0, np.maximum(ta, tb), np.where(inside, np.inf, -np.inf)).min(1).clip(None, 1)
    ov = (t1 - t0) * L
    j = int(np.argmax(ov))
    s_known, o_known = ss[c] != 2, so[c] != 2
    if c in end_cells:
        kind = "end voxel rounding"
    elif s_known == o_known:
        kind = "other"
    else:  # exactly one of the two walks entered it: who follows the geometry?
        right = "sylva" if s_known == (ov[j] > 0) else "octomap"
        kind = f"near-edge crossing, {right} right" + (" (|len| < 1 um: ambiguous)" if abs(ov[j]) < 1e-6 else "")
    summary[kind] = summary.get(kind, 0) + 1
    print(f"{c} sylva {names[ss[c]]:>8} octomap {names[so[c]]:>8}  ray {j} (scan {np.searchsorted(np.cumsum([len(s) for s in scans]), j, 'right')})"
          f" crosses it for {ov[j]:+.2e} m  -> {kind}")
print(json.dumps(summary))
