#!/usr/bin/env python3
"""Does a new sylva binary write what an old one writes? Runs the same quick commands with both
(simulate in 3D and 2D, NBV-XP, task evaluations in 2D and 3D with learned policies, a merge,
both studies, a smoke training run, the demo) and compares every output folder: each CSV
column the old binary wrote must be in the new file with the same values (the new file may add
columns), JSON files and .npy/.gif/.ply files must be equal, wall-clock values aside.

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
            if strip_wall_clock(a) != strip_wall_clock(b):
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
            folders[side][name] = str(out)
            fill = {"out": str(out), **folders[side]}
            cmd = [binary] + [x.format(**fill) for x in args]
            r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "RAYON_NUM_THREADS": os.environ.get("RAYON_NUM_THREADS", "2")})
            if r.returncode != 0:
                print(f"{name} ({side}): exit {r.returncode}: {r.stderr.strip()[-500:]}")
                failed = True
        single = [root / side / f"{name}.json" for side in ("old", "new")]
        if all(f.is_file() for f in single):
            same = strip_wall_clock(json.loads(single[0].read_text())) == strip_wall_clock(json.loads(single[1].read_text()))
            print(f"{name}: 1 file compared, {'same' if same else 'differs'}")
            failed |= not same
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
