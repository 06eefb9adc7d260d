#!/usr/bin/env bash
# sylva map vs OctoMap (liboctomap-dev) on the same saved scans: speed and voxel-state agreement.
# Prints one JSON line on stdout, the 3x3 state confusion on stderr. See README.md.
#   bash bench/octomap/compare.sh            (env: WORLD ROUTE NOISE RES SYLVA KEEP=1)
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
WORLD=${WORLD:-tree-sparse-1} ROUTE=${ROUTE:-random:30} NOISE=${NOISE:-1} RES=${RES:-0.1}
TMP=$(mktemp -d)
[ "${KEEP:-0}" = 1 ] && echo "keeping $TMP" >&2 || trap 'rm -rf "$TMP"' EXIT

if [ -z "${SYLVA:-}" ]; then (cd "$ROOT" && cargo build --release --quiet); SYLVA=$ROOT/target/release/sylva; fi
g++ -O3 -march=native -std=c++17 -o "$TMP/octomap_map" "$HERE/octomap_map.cpp" $(pkg-config --cflags --libs octomap)

"$SYLVA" simulate --world "$WORLD" --route "$ROUTE" --mode teleport --noise "$NOISE" --scans --out "$TMP/sim" >&2
"$SYLVA" map --threads 1 --scans "$TMP/sim/scans" --res "$RES" --out "$TMP/s1.npy" >&2
"$SYLVA" map --scans "$TMP/sim/scans" --res "$RES" --out "$TMP/s.npy" >&2
GRID=$(python3 -c "import json,sys; m=json.load(open(sys.argv[1])); print(m['res'], *m['origin'], *m['shape'])" "$TMP/s.json")
"$TMP/octomap_map" "$TMP/sim/scans" $GRID "$TMP/o.npy" > "$TMP/o.json"

python3 - "$TMP" <<'EOF'
import json, sys, numpy as np
d = sys.argv[1]
s1, s, o = (json.load(open(f"{d}/{n}.json")) for n in ("s1", "s", "o"))
S, S1, O = (np.load(f"{d}/{n}.npy") for n in ("s", "s1", "o"))
assert S.shape == O.shape, (S.shape, O.shape)
assert np.array_equal(S, S1), "sylva map differs between --threads 1 and default"
state = lambda a: np.where(a == 0.5, 2, np.where(a < 0.5, 0, 1))  # free / occupied / unknown
ss, so = state(S).ravel(), state(O).ravel()
conf = np.bincount(ss * 3 + so, minlength=9).reshape(3, 3)
known = (ss != 2) | (so != 2)
names = ["free", "occupied", "unknown"]
print("confusion (rows sylva, cols octomap):", *names, file=sys.stderr)
for i, n in enumerate(names):
    print(f"  {n:>9}", *(f"{v:>10}" for v in conf[i]), file=sys.stderr)
print(json.dumps({
    "scans": o["scans"], "points": o["points"],
    "sylva_s_1thread": round(s1["integrate_s"], 4), "sylva_s": round(s["integrate_s"], 4),
    "octomap_s": round(o["octomap_s"], 4),
    "octomap_insertPointCloud_s": round(o["octomap_insertPointCloud_s"], 4),
    "octomap_insertPointCloud_all_s": round(o["octomap_insertPointCloud_all_s"], 4),
    "speedup_vs_insertPointCloud_all": round(o["octomap_insertPointCloud_all_s"] / s["integrate_s"], 2),
    "speedup": round(o["octomap_s"] / s["integrate_s"], 2),
    "speedup_1thread": round(o["octomap_s"] / s1["integrate_s"], 2),
    "agreement_known": round(float((ss[known] == so[known]).mean()), 6),
    "both_known": int(((ss != 2) & (so != 2)).sum()),
    "only_sylva_known": int(((ss != 2) & (so == 2)).sum()),
    "only_octomap_known": int(((ss == 2) & (so != 2)).sum()),
}))
EOF
