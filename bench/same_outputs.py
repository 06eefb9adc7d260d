#!/usr/bin/env python3
"""Does a new sylva binary write what an old one writes? Runs the same quick commands with both
(simulate in 3D and 2D, NBV-XP, task evaluations in 2D and 3D with learned policies, a merge,
both studies, a smoke training run, the demo) and compares every output folder: each CSV
column the old binary wrote must be in the new file with the same values (the new file may add
columns), JSON files (numbers to 1e-15 relative) and .npy/.gif/.ply files must be equal,
wall-clock values aside.

    python3 bench/same_outputs.py OLD_BINARY NEW_BINARY [--keep DIR] [--only NAME,NAME]

Build the old binary from another checkout, e.g.
    git worktree add /tmp/sylva-old <commit> && cargo build --release --manifest-path /tmp/sylva-old/Cargo.toml
Run from the repository root (the commands read policies/ and configs/). Exit 0 when every
folder agrees, 1 otherwise (each difference printed).
"""

import argparse
import csv
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile

# Columns and keys that hold wall-clock measurements (they differ between any two runs).
WALL_CLOCK = {"decision_ms", "seconds", "elapsed_s", "wall_s", "secs", "time_s", "steps_per_s", "sps"}
# Columns whose name says they are wall-clock in a prefix/suffix form.
WALL_CLOCK_PARTS = ("time/", "_ms", "seconds", "per_s")

# (name, arguments after the binary; {out} is the folder, {name} another command's folder)
COMMANDS = [
    ("simulate-3d", ["simulate", "--world", "tree-sparse-1", "--route", "random:6", "--out", "{out}"]),
    ("simulate-2d", ["simulate", "--dims", "2", "--route", "random:30", "--out", "{out}"]),
    ("quality-3d", ["quality", "--gt", "{simulate-3d}/gt.npy", "--rec", "{simulate-3d}/map.npy", "--csv", "{out}.csv"]),
    ("quality-2d", ["quality", "--gt", "{simulate-2d}/gt.npy", "--rec", "{simulate-2d}/map.npy", "--csv", "{out}.csv"]),
    ("eval-nbv", ["eval", "--config", "configs/eval-nbv-quick.toml", "--max-goals", "4", "--out", "{out}"]),
    (
        "eval-task-2d",
        ["eval", "--task", "quality-2d", "--seeds", "1,2", "--max-steps", "25", "--policies",
         "random,closest-frontier,nbv-rmin,muzero:policies/quality-2d,muzero+recovery:policies/quality-2d",
         "--out", "{out}"],
    ),
    (
        "eval-task-3d",
        ["eval", "--task", "quality-3d", "--seeds", "3", "--max-steps", "12", "--policies",
         "random-frontier,muzero:policies/quality-3d", "--record", "1", "--out", "{out}"],
    ),
    ("eval-one", ["eval", "--task", "coverage-2d", "--seeds", "4,5", "--max-steps", "15", "--policies", "random", "--out", "{out}"]),
    ("eval-two", ["eval", "--task", "coverage-2d", "--seeds", "4,5", "--max-steps", "15", "--policies", "closest-frontier", "--out", "{out}"]),
    ("eval-merge", ["eval", "--task", "coverage-2d", "--merge", "{eval-one},{eval-two}", "--out", "{out}"]),
    ("study-metrics", ["study", "metrics", "--config", "configs/study-metrics-quick.toml", "--out", "{out}"]),
    ("study-viewpoints", ["study", "viewpoints", "--config", "configs/study-viewpoints-quick.toml", "--out", "{out}"]),
    ("predictor-train", ["predictor", "train", "--config", "configs/study-viewpoints-quick.toml", "--out", "{out}.json"]),
    ("train-smoke", ["train", "--config", "smoke", "--out", "{out}"]),
    ("demo", ["demo", "--goals", "6", "--out", "{out}"]),
]


def wall_clock(name: str) -> bool:
    return name in WALL_CLOCK or any(p in name for p in WALL_CLOCK_PARTS)


def same_value(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        x, y = float(a), float(b)
    except ValueError:
        return {a, b} <= {"true", "1"} or {a, b} <= {"false", "0"}
    return x == y or (math.isnan(x) and math.isnan(y))


def compare_csv(old: pathlib.Path, new: pathlib.Path) -> list:
    with open(old, newline="") as f:
        a = list(csv.DictReader(f))
    with open(new, newline="") as f:
        b = list(csv.DictReader(f))
    if len(a) != len(b):
        return [f"{new}: {len(b)} rows, the old file has {len(a)}"]
    problems = []
    for i, (x, y) in enumerate(zip(a, b)):
        for k, v in x.items():
            if wall_clock(k):
                continue
            if k not in y:
                return [f"{new}: column `{k}` is gone"]
            if not same_value(v, y[k]):
                problems.append(f"{new}: row {i + 2}, `{k}`: {v} (old) against {y[k]} (new)")
    return problems[:20]


def same_json(a, b) -> bool:
    """Equal JSON values, numbers to 1e-15 relative: serde_json's default float parser can be
    one unit in the last place off, so a file written from numbers read back from JSON (as
    `predictor train` once wrote its file) differs from one written from the numbers themselves
    in the last digit."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_json(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_json(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or abs(a - b) <= 1e-15 * max(abs(a), abs(b))
    return a == b


def strip_wall_clock(v):
    if isinstance(v, dict):
        return {k: strip_wall_clock(x) for k, x in v.items() if not wall_clock(k)}
    if isinstance(v, list):
        return [strip_wall_clock(x) for x in v]
    return v


def compare_folder(old: pathlib.Path, new: pathlib.Path) -> tuple:
    problems, checked = [], 0
    for f in sorted(old.rglob("*")):
        if not f.is_file():
            continue
        rel = f.relative_to(old)
        # TensorBoard files are named by the clock; checkpoints hold burn records, into which
        # burn writes a random parameter id (so their CRCs in meta.json differ run to run):
        # training is compared by metrics.csv.
        if rel.parts[0] in ("tb", "checkpoints"):
            continue
        g = new / rel
        if not g.exists():
            problems.append(f"{g}: missing")
            continue
        if f.suffix == ".csv":
            problems += compare_csv(f, g)
        elif f.suffix == ".json" and f.stat().st_size < 50_000_000:
            try:
                a, b = json.loads(f.read_text()), json.loads(g.read_text())
            except (UnicodeDecodeError, json.JSONDecodeError):
                continue
            if not same_json(strip_wall_clock(a), strip_wall_clock(b)):
                problems.append(f"{g}: differs")
        elif f.suffix in (".npy", ".gif", ".ply"):
            if f.read_bytes() != g.read_bytes():
                problems.append(f"{g}: differs")
        else:
            continue  # reports, figures, logs, checkpoints: words and timings, not outputs to compare
        checked += 1
    return problems, checked


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--keep", help="write the folders here instead of a temporary folder")
    p.add_argument("--only", help="comma-separated command names")
    a = p.parse_args()
    only = set(a.only.split(",")) if a.only else {n for n, _ in COMMANDS}
    # A command reads the folders of the commands its arguments name.
    for n, args in COMMANDS:
        if n in only:
            only |= {m for m, _ in COMMANDS if any(f"{{{m}}}" in x for x in args)}
    root = pathlib.Path(a.keep or tempfile.mkdtemp(prefix="sylva-same-"))
    failed = False
    folders = {"old": {}, "new": {}}
    for name, args in COMMANDS:
        if name not in only:
            continue
        for side, binary in (("old", a.old), ("new", a.new)):
            out = root / side / name
            out.parent.mkdir(parents=True, exist_ok=True)
            folders[side][name] = str(out)
            fill = {"out": str(out), **folders[side]}
            cmd = [binary] + [x.format(**fill) for x in args]
            r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "RAYON_NUM_THREADS": os.environ.get("RAYON_NUM_THREADS", "2")})
            if r.returncode != 0:
                print(f"{name} ({side}): exit {r.returncode}: {r.stderr.strip()[-500:]}")
                failed = True
        for ext in ("json", "csv"):
            single = [root / side / f"{name}.{ext}" for side in ("old", "new")]
            if not all(f.is_file() for f in single):
                continue
            if ext == "json":
                a_, b_ = (strip_wall_clock(json.loads(f.read_text())) for f in single)
                problems = [] if same_json(a_, b_) else [f"{single[1]}: differs"]
            else:
                problems = compare_csv(*single)
            print(f"{name}: 1 file compared, {'same' if not problems else f'{len(problems)} differences'}")
            for x in problems:
                print(f"  {x}")
            failed |= bool(problems)
        if (root / "old" / name).is_dir() and (root / "new" / name).is_dir():
            problems, checked = compare_folder(root / "old" / name, root / "new" / name)
            print(f"{name}: {checked} files compared, {'same' if not problems else f'{len(problems)} differences'}")
            for x in problems:
                print(f"  {x}")
            failed |= bool(problems)
    print(f"folders under {root}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
