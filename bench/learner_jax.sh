#!/usr/bin/env bash
# The learner anchor: `sylva bench learner` against the same MuZero gradient step in JAX on the
# CPU (bench/learner_jax.py), alternated (sylva, jax, sylva, jax) on 2 threads and on 1, for
# each config; prints one JSON object with ms per gradient step of each and the ratio sylva/jax.
# Makes target/jax-venv (pinned jax[cpu] and numpy from PyPI) the first time. 4-6 min on 2 cores.
#   bash bench/learner_jax.sh            (env: CONFIGS="quality-3d coverage-2d" STEPS=30 WARMUP=3
#                                          REPS=2 THREADS="2 1" PARTS=1 SYLVA=target/release/sylva)
# 1 thread: sylva --threads 1, XLA_FLAGS="--xla_cpu_multi_thread_eigen=false
# intra_op_parallelism_threads=1", both under taskset -c 0; 2 threads: --threads 2 and XLA's
# default pool, both under taskset -c 0-1. JAX's compile and warm-up steps are not timed, nor
# are sylva's warm-up steps.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"
JAX_VERSION=0.10.2
NUMPY_VERSION=2.4.6
VENV=$ROOT/target/jax-venv
CONFIGS=${CONFIGS:-"quality-3d coverage-2d"}
STEPS=${STEPS:-30} WARMUP=${WARMUP:-3} REPS=${REPS:-2} THREADS=${THREADS:-"2 1"} PARTS=${PARTS:-1}
T0=$(date +%s)

if ! "$VENV/bin/python" -c "import jax, numpy, sys; sys.exit(jax.__version__ != '$JAX_VERSION' or numpy.__version__ != '$NUMPY_VERSION')" 2>/dev/null; then
  echo "making $VENV (jax[cpu]==$JAX_VERSION, numpy==$NUMPY_VERSION)" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet "jax[cpu]==$JAX_VERSION" "numpy==$NUMPY_VERSION"
fi
if [ -z "${SYLVA:-}" ]; then
  SYLVA=$ROOT/target/release/sylva
  [ -x "$SYLVA" ] || cargo build --release
fi

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
for cfg in $CONFIGS; do
  for t in $THREADS; do
    cpus="0-$((t - 1))"
    if [ "$t" = 1 ]; then xla="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"; else xla=""; fi
    for rep in $(seq "$REPS"); do
      extra=""
      if [ "$PARTS" = 1 ] && [ "$rep" = 1 ]; then extra="--parts"; fi
      echo "$cfg, $t thread(s), run $rep: sylva" >&2
      taskset -c "$cpus" "$SYLVA" --threads "$t" bench learner --config "$cfg" --steps "$STEPS" \
        --warmup "$WARMUP" --json > "$TMP/sylva.$cfg.$t.$rep.json"
      echo "$cfg, $t thread(s), run $rep: jax" >&2
      XLA_FLAGS="$xla" taskset -c "$cpus" "$VENV/bin/python" bench/learner_jax.py --config "$cfg" \
        --sylva "$SYLVA" --steps "$STEPS" --warmup "$WARMUP" --threads "$t" --patches $extra \
        > "$TMP/jax.$cfg.$t.$rep.json"
    done
  done
done

python3 - "$TMP" "$CONFIGS" "$THREADS" "$REPS" "$(($(date +%s) - T0))" "$(nproc)" <<'EOF'
import json, statistics, sys
tmp, configs, threads, reps, wall, cores = sys.argv[1], sys.argv[2].split(), sys.argv[3].split(), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
load = lambda n: json.load(open(f"{tmp}/{n}.json"))
r2 = lambda x: round(x, 2)
out = {"what": "ms per learner gradient step; sylva: `gradient` phase (forward, loss, backward, Adam) "
               "and the whole step's median (with the batch); jax: the jitted step's mean and median "
               "(host batch in, losses out), `patches`: the same step with each conv as one matrix "
               "product over its patches", "cores": int(cores), "configs": {}}
for cfg in configs:
    c = {}
    for t in threads:
        s = [load(f"sylva.{cfg}.{t}.{r}") for r in range(1, reps + 1)]
        j = [load(f"jax.{cfg}.{t}.{r}") for r in range(1, reps + 1)]
        grad = [next(p["ms_per_step"] for p in x["phases"] if p["phase"] == "gradient") for x in s]
        batch = [next(p["ms_per_step"] for p in x["phases"] if p["phase"] == "batch") for x in s]
        jm, jmed = [x["mean_ms"] for x in j], [x["median_ms"] for x in j]
        pm = [x["patches"]["mean_ms"] for x in j]
        mean = statistics.fmean
        c[f"{t}_threads"] = {
            "sylva_gradient_ms": [r2(v) for v in grad],
            "sylva_batch_ms": [r2(v) for v in batch],
            "sylva_step_median_ms": [r2(x["median_ms"]) for x in s],
            "jax_mean_ms": [r2(v) for v in jm],
            "jax_median_ms": [r2(v) for v in jmed],
            "jax_patches_mean_ms": [r2(v) for v in pm],
            "ratio_sylva_over_jax": r2(mean(grad) / mean(jm)),
            "ratio_sylva_over_jax_patches": r2(mean(grad) / mean(pm)),
            "jax_compile_s": j[0]["compile_s"],
            "jax_parts_ms": j[0].get("parts_ms"),
        }
    j0 = load(f"jax.{cfg}.{threads[0]}.1")
    c.update({"input": j0["input"], "batch": j0["batch"], "unroll": j0["unroll"],
              "parameters": j0["parameters"], "forward_flops": j0["flops_forward"],
              "xla_step_flops_estimate": j0["xla_flops_estimate"], "backend": j0["backend"]})
    out["configs"][cfg] = c
out["wall_s"] = wall
print(json.dumps(out, indent=1))
EOF
