#!/usr/bin/env bash
# The no-ground-truth estimates against measured quality (docs/assess.md's table): for each
# world and localization-noise level, simulate a run with a 3-station Total-Station-like survey,
# assess its sensor-frame scans against the survey, and print Spearman's ρ of the predictor,
# −MME and −MPV with the measured term of Q, for occupied and empty cuboids.
#   bash scripts/assess-study.sh OUT_DIR [SYLVA_BINARY]
set -euo pipefail
out=${1:?usage: scripts/assess-study.sh OUT_DIR [SYLVA_BINARY]}
sylva=${2:-target/release/sylva}
mkdir -p "$out"
run() { # name, simulate flags, assess flags
  local name=$1 sim=$2 assess=$3
  [ -f "$out/$name/assessed/measured.json" ] && return
  rm -rf "$out/$name"
  # shellcheck disable=SC2086
  "$sylva" simulate $sim --scans --scan-format pcd --tls 3 --out "$out/$name/sim" > /dev/null
  # shellcheck disable=SC2086
  "$sylva" assess --scans "$out/$name/sim/scans" --poses "$out/$name/sim/poses.tum" \
    --grid "$out/$name/sim/grid.json" --reference "$out/$name/sim/reference.ply" $assess \
    --out "$out/$name/assessed" > /dev/null
  rm -rf "$out/$name/sim/scans" "$out/$name/sim/map.npy" "$out/$name/assessed/map.npy"
}
for noise in 0 1 2; do
  for world in tree-sparse-1 tree-dense-1; do
    run "$world-n$noise" "--world $world --route random:40 --noise $noise" ""
  done
  run "site-n$noise" "--world site --mode husky --route random:12 --noise $noise" "--preset real"
done
run "site-n1-frame0.1" "--world site --mode husky --route random:12 --noise 1 --frame-error 0.1" "--preset real"
python3 - "$out" <<'PY'
import json, pathlib, sys
root = pathlib.Path(sys.argv[1])
print("| run | cuboids | n | predictor | −MME (n) | predictor there | difference [95 %] | −MPV | difference [95 %] | measured Q |")
print("|---|---|---|---|---|---|---|---|---|---|")
for d in sorted(root.iterdir()):
    f = d / "assessed" / "measured.json"
    if not f.is_file():
        continue
    m = json.loads(f.read_text())
    r = {(x["set"], x["estimate"]): x for x in m["rho"]}
    fmt = lambda v: "–" if v is None else f"{v:+.3f}"
    def diff(x):
        i = x.get("difference_95")
        if not i or i[0] is None:
            return "–"
        verdict = "better" if i[0] > 0 else "worse" if i[1] < 0 else "tied"
        return f"[{i[0]:+.3f}, {i[1]:+.3f}] {verdict}"
    for s in ["occ", "empty"]:
        p, e, v = r[(s, "predicted")], r[(s, "-mme")], r[(s, "-mpv")]
        print(f"| {d.name} | {'occupied' if s == 'occ' else 'empty'} | {p['n']} | {fmt(p['rho'])} | "
              f"{fmt(e['rho'])} ({e['n']}) | {fmt(e['predicted_same'])} | {diff(e)} | {fmt(v['rho'])} | "
              f"{diff(v)} | {m['summary']['q']:.4f} |")
PY
