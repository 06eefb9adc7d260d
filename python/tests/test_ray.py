"""sylva.ray on a local Ray cluster of 2 CPUs: an evaluation sweep equal to the CLI's, and a
smoke training with two self-play actors whose loss falls."""

import csv
import subprocess
import sys

import pytest

import sylva

ray = pytest.importorskip("ray")
import sylva.ray as sray  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _rows(path, drop=()):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def test_an_eval_sweep_on_ray_writes_the_clis_numbers(tmp_path):
    args = dict(task="coverage-2d", policies="closest-frontier,random", seeds=[1, 2], max_steps=20, episodes_per_seed=2)
    rows = sray.evaluate(out=tmp_path / "ray", jobs_per_task=3, **args)
    local = sylva.evaluate(out=tmp_path / "local", **args)
    assert [r["policy"] for r in rows] == ["closest-frontier", "random"]
    assert rows[0]["episodes"] == 4
    for a, b in zip(rows, local):
        a.pop("decision_ms"), b.pop("decision_ms")  # wall-clock
        assert a == b
    assert _rows(tmp_path / "ray" / "steps.csv") == _rows(tmp_path / "local" / "steps.csv")
    drop = ("decision_ms",)
    assert _rows(tmp_path / "ray" / "episodes.csv", drop) == _rows(tmp_path / "local" / "episodes.csv", drop)
    assert (tmp_path / "ray" / "curves.png").stat().st_size > 0


def test_smoke_training_with_two_actors_lowers_the_loss_and_exports_a_policy(tmp_path):
    out = tmp_path / "run"
    summary = sray.train("smoke", out, actors=2, steps_per_call=6)
    assert summary["learner_steps"] == 60 and summary["actors"] == 2
    rows = _rows(out / "metrics.csv")
    assert len(rows) == 6
    first, last = float(rows[0]["loss/total"]), float(rows[-1]["loss/total"])
    assert last < 0.8 * first, f"loss/total {first} -> {last}"
    assert any(int(float(r["episode/count"])) >= 1 for r in rows)
    # The exported policy plays its task.
    env = sylva.make("coverage-2d", max_steps=24)
    policy = sylva.load_policy(summary["policy"])
    obs, info = env.reset(seed=1)
    assert 0 <= policy.act(obs, info) < 9
    with pytest.raises(ValueError, match="not empty"):
        sray.train("smoke", out)
    # The actors are gone: their CPUs are free again.
    import time

    for _ in range(100):
        if ray.available_resources().get("CPU", 0) == 2:
            break
        time.sleep(0.1)
    assert ray.available_resources().get("CPU", 0) == 2


def test_the_command_line_checks_its_arguments_before_starting_ray(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "sylva.ray", "eval", "--task", "coverage-2d", "--policies", "nope", "--out", str(tmp_path / "x")],
        capture_output=True, text=True,
    )
    assert r.returncode == 2
    assert r.stderr.strip().startswith("error: unknown policy `nope`"), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("")
    with pytest.raises(ValueError, match="folder exists and is not empty"):
        sray.evaluate("coverage-2d", "random", [1], tmp_path / "full")


def test_the_command_lines_seeds_are_the_clis():
    assert sray._seed_list("5, 6,7") == [5, 6, 7]
    with pytest.raises(ValueError, match=r"--seeds `1\.\.3`: expected comma-separated integers"):
        sray._seed_list("1..3")
    with pytest.raises(ValueError, match="--seeds: empty list"):
        sray._seed_list(" , ")
