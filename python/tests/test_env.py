"""The Gymnasium envs: Gymnasium's own checker, seeding, both autoreset modes against single
envs step by step, errors, rendering."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import sylva


@pytest.mark.parametrize("task", sylva.TASKS)
def test_gymnasium_check_env(task):
    env = gymnasium.make(f"sylva/{task}-v0", max_steps=20, render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=False)


def test_same_seed_same_episode_and_other_seed_another():
    def episode(seed):
        env = sylva.make("quality-2d", max_steps=40)
        obs, info = env.reset(seed=seed)
        out = [obs.copy()]
        rng = np.random.default_rng(0)
        done = False
        while not done:
            a = rng.choice(np.flatnonzero(info["action_mask"]))
            obs, r, te, tr, info = env.step(a)
            out.append((obs.copy(), r))
            done = te or tr
        return out

    a, b, c = episode(7), episode(7), episode(8)
    assert len(a) == len(b)
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a[1:], b[1:]))
    assert not np.array_equal(a[0], c[0])


def _policy(masks, rng):
    return np.array([rng.choice(np.flatnonzero(m)) for m in masks])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_matches_single_envs_step_by_step(mode):
    n, seed, steps = 3, 11, 40
    venv = sylva.make_vec("coverage-2d", num_envs=n, autoreset_mode=mode, max_steps=12)
    assert venv.metadata["autoreset_mode"] == mode
    obs, infos = venv.reset(seed=seed)
    singles = [sylva.make("coverage-2d", max_steps=12) for _ in range(n)]
    episode = [0] * n
    ref = [s.reset(seed=sylva.derive_seed(seed, i, 0)) for i, s in enumerate(singles)]
    for i in range(n):
        assert np.array_equal(obs[i], ref[i][0])
    pending = [False] * n  # NEXT_STEP: this env resets on the next step
    rng = np.random.default_rng(1)
    for _ in range(steps):
        actions = _policy(infos["action_mask"], rng)
        obs, rewards, te, tr, infos = venv.step(actions)
        for i, s in enumerate(singles):
            if pending[i]:
                episode[i] += 1
                o, info = s.reset(seed=sylva.derive_seed(seed, i, episode[i]))
                assert np.array_equal(obs[i], o) and rewards[i] == 0.0 and not (te[i] or tr[i])
                pending[i] = False
                continue
            o, r, t1, t2, info = s.step(actions[i])
            assert rewards[i] == r and te[i] == t1 and tr[i] == t2
            if (t1 or t2) and mode == AutoresetMode.SAME_STEP:
                assert np.array_equal(infos["final_obs"][i], o) and infos["_final_obs"][i]
                episode[i] += 1
                o, info = s.reset(seed=sylva.derive_seed(seed, i, episode[i]))
            elif t1 or t2:
                pending[i] = True
            assert np.array_equal(obs[i], o)
            assert np.array_equal(infos["action_mask"][i], info["action_mask"])
    assert sum(episode) > 0, "no episode ended: the test checks no autoreset"


def test_copy_false_reuses_one_array():
    venv = sylva.make_vec("coverage-2d", num_envs=2, seed=3, copy=False)
    o1, infos = venv.reset()
    o2, *_ = venv.step(_policy(infos["action_mask"], np.random.default_rng(0)))
    assert o1 is o2 or np.shares_memory(o1, o2)
    assert venv.observation_space.shape == (2, *venv.single_observation_space.shape)


def test_bad_arguments_raise_value_errors_with_the_cli_messages():
    with pytest.raises(ValueError, match="unknown task preset `nope`"):
        sylva.make("nope")
    with pytest.raises(ValueError, match="`max_steps` = 0 is out of range"):
        sylva.make("quality-2d", max_steps=0)
    with pytest.raises(ValueError, match="unknown field `no_such_key`"):
        sylva.make("quality-2d", no_such_key=1)
    env = sylva.make("quality-2d")
    env.reset(seed=1)
    with pytest.raises(ValueError, match="action 9: allowed 0 ..= 8"):
        env.step(9)
    with pytest.raises(ValueError, match="num_envs = 0 is out of range"):
        sylva.make_vec("quality-2d", num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        sylva.make_vec("quality-2d", num_envs=1, autoreset_mode="disabled")
    venv = sylva.make_vec("quality-2d", num_envs=2, seed=1)
    venv.reset()
    with pytest.raises(ValueError, match="1 actions for 2 envs"):
        venv.step([0])


def test_render_is_an_rgb_array():
    env = sylva.make("quality-2d", render_mode="rgb_array")
    env.reset(seed=2)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 3
    venv = sylva.make_vec("quality-2d", num_envs=2, seed=2, render_mode="rgb_array")
    venv.reset()
    assert [f.shape for f in venv.render()] == [img.shape, img.shape]


def _rss_kb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


@pytest.mark.skipif(not __import__("os").path.exists("/proc/self/status"), reason="needs /proc")
def test_a_hundred_thousand_steps_do_not_grow_memory():
    n = 16
    venv = sylva.make_vec("coverage-2d", num_envs=n, seed=5, copy=False, max_steps=50)
    obs, infos = venv.reset()
    rng = np.random.default_rng(2)
    steps = 100_000 // n
    rss = []
    for k in range(steps):
        obs, r, te, tr, infos = venv.step(rng.integers(0, 9, n))
        if k in (steps // 4, steps - 1):
            rss.append(_rss_kb())
    # Episodes of 50 steps: the last three quarters replay the same work and must not hold
    # more memory (a few MB of allocator slack allowed).
    assert rss[1] - rss[0] < 16 * 1024, f"resident memory grew from {rss[0]} kB to {rss[1]} kB"


def test_evaluate_gives_the_cli_numbers(tmp_path):
    import subprocess, csv, pathlib
    sylva_bin = pathlib.Path(__file__).resolve().parents[2] / "target" / "release" / "sylva"
    if not sylva_bin.exists():
        pytest.skip("the sylva binary is not built")
    args = dict(task="quality-2d", policies=["closest-frontier", "random"], seeds=[5, 6], max_steps=30)
    rows = sylva.evaluate(out=tmp_path / "py", **args)
    subprocess.run(
        [str(sylva_bin), "eval", "task", "--task", "quality-2d", "--policies", "closest-frontier,random",
         "--seeds", "5,6", "--max-steps", "30", "--out", str(tmp_path / "cli")],
        check=True, capture_output=True,
    )
    with open(tmp_path / "cli" / "summary.csv", newline="") as f:
        cli = list(csv.DictReader(f))
    assert [r["policy"] for r in rows] == ["closest-frontier", "random"]
    # Typed by the schema: counts are ints, measures floats, an empty cell None.
    assert type(rows[0]["episodes"]) is int and rows[0]["episodes"] == 2
    assert type(rows[0]["qroi_auc"]) is float and type(rows[0]["qroi_auc_lo"]) is float
    assert rows[0]["steps_to_70"] is None or type(rows[0]["steps_to_70"]) is float
    for py_row, cli_row in zip(rows, cli):
        assert list(py_row) == list(cli_row)
        for k, v in cli_row.items():
            if k in ("policy", "task"):
                assert py_row[k] == v
            elif k != "decision_ms":  # wall-clock
                assert (py_row[k] is None and v == "") or py_row[k] == float(v), k
    # The comparisons: the one that is not the best baseline of qroi_auc against the one that is.
    best = max(rows, key=lambda r: r["qroi_auc"])["policy"]
    c = [c for c in rows.comparisons if c["measure"] == "qroi_auc"]
    assert len(c) == 1 and c[0]["reference"] == best and c[0]["pairs"] == 2
    assert c[0]["verdict"] in ("better", "worse", "tied") and 0.0 <= c[0]["p_improve"] <= 1.0
    # In memory, nothing written: the same numbers.
    again = sylva.evaluate(**args)
    assert [{k: v for k, v in r.items() if k != "decision_ms"} for r in again] == [
        {k: v for k, v in r.items() if k != "decision_ms"} for r in rows
    ]
    with pytest.raises(ValueError, match="unknown policy"):
        sylva.evaluate("quality-2d", "nope", [1], tmp_path / "bad")
    with pytest.raises(ValueError, match="`episodes_per_seed` = 0 is out of range"):
        sylva.evaluate("quality-2d", "random", [1], episodes_per_seed=0)
    with pytest.raises(ValueError, match="reference `nbv-rmin`: not one of"):
        sylva.evaluate("quality-2d", "random", [1], reference="nbv-rmin")


def test_gymnasium_make_vec_gives_the_native_vector_env():
    venv = gymnasium.make_vec("sylva/coverage-2d-v0", num_envs=3, max_steps=10)
    assert isinstance(venv, sylva.SylvaVectorEnv) and venv.num_envs == 3
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=2)
    assert obs.shape == (3,) + venv.single_observation_space.shape and info["action_mask"].shape == (3, 9)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_gymnasiums_own_vector_envs_run_sylva_envs(mode):
    # Every info value fits NumPy's standard dtypes (world_seed is a uint64: about half of all
    # seeds are >= 2**63), and "async" forks its workers (Python 3.11's default start method)
    # after this process has run sylva's threads.
    sylva.make_vec("coverage-2d", num_envs=2, seed=1, max_steps=3).reset()
    envs = gymnasium.make_vec("sylva/coverage-2d-v0", num_envs=2, vectorization_mode=mode, max_steps=4)
    try:
        seeds = set()
        for seed in range(20):
            obs, info = envs.reset(seed=seed)
            assert obs.shape == (2, 3, 60, 60)
            assert info["world_seed"].dtype == np.uint64
            seeds |= {int(s) for s in info["world_seed"]}
            obs, rewards, terminated, truncated, info = envs.step(np.zeros(2, dtype=np.int64))
            assert rewards.shape == (2,)
        assert any(s >= 2**63 for s in seeds), "no seed above 2**63 in 40 episodes"
        # The same episode as a single env plays.
        single = sylva.make("coverage-2d", max_steps=4)
        _, i0 = single.reset(seed=19)
        obs, info = envs.reset(seed=19)
        assert int(info["world_seed"][0]) == int(i0["world_seed"])
    finally:
        envs.close()


def _child_steps(queue):
    env = sylva.make("coverage-2d", max_steps=3)
    obs, info = env.reset(seed=5)
    env.step(1)
    queue.put(float(info["discovered"]))


def test_a_forked_child_runs_envs_after_the_parent_did():
    import multiprocessing as mp

    env = sylva.make("coverage-2d", max_steps=3)
    _, info = env.reset(seed=5)
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child_steps, args=(q,))
    p.start()
    p.join(timeout=60)
    if p.is_alive():
        p.kill()
        pytest.fail("the forked child hung")
    assert p.exitcode == 0
    assert q.get(timeout=5) == float(info["discovered"])


def test_action_masks_are_the_last_infos():
    env = sylva.make("coverage-2d", max_steps=5)
    with pytest.raises(ValueError, match="reset it first"):
        env.action_masks()
    _, info = env.reset(seed=3)
    assert (env.action_masks() == info["action_mask"]).all() and env.action_masks().dtype == bool
    _, _, _, _, info = env.step(int(np.flatnonzero(info["action_mask"])[-1]))
    assert (env.action_masks() == info["action_mask"]).all()
    venv = sylva.make_vec("coverage-2d", num_envs=3, seed=2, max_steps=5)
    _, infos = venv.reset()
    assert venv.action_masks().shape == (3, 9)
    _, _, _, _, infos = venv.step(np.zeros(3, dtype=np.int64))
    assert (venv.action_masks() == infos["action_mask"]).all()


def test_uint8_observations_are_the_float32_ones_times_255_rounded():
    f = sylva.make("coverage-2d", max_steps=4)
    u = sylva.make("coverage-2d", max_steps=4, observation={"dtype": "uint8"})
    assert u.observation_space == gymnasium.spaces.Box(0, 255, f.observation_space.shape, np.uint8)
    check_env(gymnasium.make("sylva/coverage-2d-v0", max_steps=4, observation={"dtype": "uint8"}).unwrapped)
    (of, _), (ou, _) = f.reset(seed=5), u.reset(seed=5)
    for _ in range(4):
        assert ou.dtype == np.uint8 and (ou == np.rint(of * 255)).all()
        assert 0 < len(np.unique(ou)) < 256
        a = int(np.flatnonzero(f.action_masks())[-1])
        (of, *_), (ou, *_) = f.step(a), u.step(a)
    # The vector env, with every env ending at the same step (each final_obs an array).
    vf = sylva.make_vec("coverage-2d", num_envs=2, seed=1, max_steps=2, autoreset_mode="same-step")
    vu = sylva.make_vec("coverage-2d", num_envs=2, seed=1, max_steps=2, autoreset_mode="same-step", observation={"dtype": "uint8"})
    assert vu.single_observation_space.dtype == np.uint8
    (of, _), (ou, _) = vf.reset(), vu.reset()
    for _ in range(2):
        (of, _, _, tf, inf), (ou, _, _, tu, inu) = vf.step(np.zeros(2)), vu.step(np.zeros(2))
        assert ou.dtype == np.uint8 and (ou == np.rint(of * 255)).all()
    assert tf.all() and tu.all()
    for i in range(2):
        assert inu["final_obs"][i].dtype == np.uint8 and (inu["final_obs"][i] == np.rint(inf["final_obs"][i] * 255)).all()
        assert inu["final_info"][i]["step"] == 2
    with pytest.raises(ValueError, match="unknown variant `float16`, expected `float32` or `uint8`"):
        sylva.make("coverage-2d", observation={"dtype": "float16"})
