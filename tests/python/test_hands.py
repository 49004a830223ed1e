"""The Python module (`import hands`) on the real batch, atlas and learners: shapes, next-step
autoreset, terminated vs truncated, refusals, determinism, bit-identity with `hands run` and a
trained run's evaluation, and the lifetime of zero-copy views.

ctest runs it with PYTHONPATH at the build tree's python/ and HANDS_BINARY at the `hands` binary.
"""
import csv
import gc
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

import hands

SIZE = 32  # small images: the tests check semantics and bits, not looks


def hands_binary() -> str:
    path = os.environ.get("HANDS_BINARY") or str(pathlib.Path(hands.__file__).resolve().parents[2] / "hands")
    assert os.path.isfile(path), f"no hands binary at {path} (set HANDS_BINARY)"
    return path


def random_actions(rng, env):
    return rng.uniform(-1, 1, size=(env.num_envs, env.single_action_space.shape[0])).astype(np.float32)


def rollout(env, actions_seq):
    """Every step's (obs, reward, terminated, truncated, info) of a rollout, as copies."""
    out = []
    for a in actions_seq:
        obs, r, term, trunc, info = env.step(a)
        out.append(({k: v.copy() for k, v in obs.items()}, r.copy(), term.copy(), trunc.copy(),
                    {k: v.copy() for k, v in info.items()}))
    return out


def assert_same_rollouts(a, b):
    assert len(a) == len(b)
    for t, (x, y) in enumerate(zip(a, b)):
        for k in x[0]:
            np.testing.assert_array_equal(x[0][k], y[0][k], err_msg=f"obs[{k}] at step {t}")
        for i, name in ((1, "reward"), (2, "terminated"), (3, "truncated")):
            np.testing.assert_array_equal(x[i], y[i], err_msg=f"{name} at step {t}")
        for k in x[4]:
            np.testing.assert_array_equal(x[4][k], y[4][k], err_msg=f"info[{k}] at step {t}")


def test_shapes_dtypes_and_spaces():
    env = hands.make("button-press", 3, cameras=("h", "3"), size=SIZE)
    obs, info = env.reset(seed=1)
    assert env.num_envs == 3
    assert obs["pixels"].shape == (3, 2, 3, SIZE, SIZE) and obs["pixels"].dtype == np.uint8
    assert obs["proprio"].shape == (3, 4) and obs["proprio"].dtype == np.float32
    assert env.single_observation_space["pixels"].shape == (2, 3, SIZE, SIZE)
    assert env.observation_space["pixels"].shape == (3, 2, 3, SIZE, SIZE)
    assert env.single_observation_space["proprio"].shape == (4,)
    assert env.single_action_space.shape == (4,) and env.action_space.shape == (3, 4)
    assert env.metadata["autoreset_mode"] == hands.AutoresetMode.NEXT_STEP
    assert info["first"].all() and info["first"].dtype == np.bool_
    assert obs["pixels"].max() > obs["pixels"].min()  # a real picture, not a blank buffer
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert r.shape == (3,) and r.dtype == np.float32
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and term.shape == trunc.shape == (3,)
    assert set(info) >= {"success", "episode_success", "first", "episode_step"}
    assert info["success"].dtype == np.bool_ and info["episode_step"].tolist() == [1, 1, 1]
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (3 * SIZE + 2 * 2, 2 * SIZE + 2, 3)
    # Three cameras, and none.
    e3 = hands.make("button-press", 2, cameras="h,3,3'", size=SIZE)
    assert e3.reset()[0]["pixels"].shape == (2, 3, 3, SIZE, SIZE)
    e0 = hands.make("button-press", 2, cameras=(), size=SIZE)
    assert set(e0.reset()[0]) == {"proprio"}
    with pytest.raises(ValueError, match="no cameras"):
        e0.render()


def test_next_step_autoreset_on_a_three_step_episode():
    rng = np.random.default_rng(0)
    env = hands.make("button-press", 2, cameras=("h",), size=SIZE, episode_steps=3, seed=5)
    twin = hands.make("button-press", 2, cameras=("h",), size=SIZE, episode_steps=3, seed=5)
    env.reset()
    twin.reset()
    for t in range(1, 4):
        a = random_actions(rng, env)
        obs, r, term, trunc, info = env.step(a)
        twin.step(a)
        assert not term.any()
        assert trunc.all() == (t == 3) and trunc.any() == (t == 3), f"step {t}"
        assert not info["first"].any() and info["episode_step"].tolist() == [t, t]
        assert (r != 0).all()
    # The step after the time limit resets: its action is ignored, reward 0, not done, first.
    obs, r, term, trunc, info = env.step(np.ones((2, 4), np.float32))
    assert r.tolist() == [0.0, 0.0] and not term.any() and not trunc.any()
    assert info["first"].all() and info["episode_step"].tolist() == [0, 0]
    # ... the same observation as with any other action, and as an explicit reset: the envs'
    # second layouts from their own streams.
    obs2 = twin.step(-np.ones((2, 4), np.float32))[0]
    for k in obs:
        np.testing.assert_array_equal(obs[k], obs2[k])
    third = hands.make("button-press", 2, cameras=("h",), size=SIZE, episode_steps=3, seed=5)
    third.reset()
    for _ in range(3):
        third.step(np.zeros((2, 4), np.float32))
    obs3, info3 = third.reset()  # not fresh: new episodes from the streams
    assert info3["first"].all()
    for k in obs:
        np.testing.assert_array_equal(obs[k], obs3[k])


def test_terminated_is_success_truncated_is_the_time_limit():
    # The cube suite ends an episode at success (terminated); Meta-World only at the time limit.
    env = hands.make("cube-grasp", 4, cameras=(), seed=0)
    env.reset()
    steps = env.episode_steps
    seen_terminated = False
    for t in range(1, steps + 1):
        obs, r, term, trunc, info = env.step(env.expert_actions())
        assert not (term & trunc).any()
        # terminated only with success at that step; truncated only at the limit
        assert (info["success"][term]).all()
        assert (info["episode_step"][trunc] == steps).all()
        seen_terminated |= bool(term.any())
    assert seen_terminated, "the cube expert never succeeded: no terminated episode to check"
    mw = hands.make("button-press", 2, cameras=(), episode_steps=4)
    mw.reset()
    for t in range(1, 5):
        _, _, term, trunc, _ = mw.step(mw.expert_actions())
        assert not term.any() and trunc.all() == (t == 4)


def test_nan_and_wrong_shapes_are_refused_before_any_env_moves():
    env = hands.make("button-press", 3, cameras=("h",), size=SIZE, seed=2)
    ref = hands.make("button-press", 3, cameras=("h",), size=SIZE, seed=2)
    env.reset()
    ref.reset()
    a = np.zeros((3, 4), np.float32)
    bad = a.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"env 1, component 2 is NaN"):
        env.step(bad)
    bad[1, 2] = np.inf
    with pytest.raises(ValueError, match=r"env 1, component 2 is infinite"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"expected shape \(3, 4\).*got \(3, 5\)"):
        env.step(np.zeros((3, 5), np.float32))
    with pytest.raises(ValueError, match=r"got \(12,\)"):
        env.step(np.zeros(12, np.float32))
    # Nothing moved: the next valid step is the one of an env that never saw the bad ones.
    assert_same_rollouts(rollout(env, [a + 0.5]), rollout(ref, [a + 0.5]))
    with pytest.raises(ValueError, match="split"):
        hands.make("button-press", 2, split="val")
    with pytest.raises(ValueError, match="camera"):
        hands.make("button-press", 2, cameras=("x",))
    with pytest.raises(ValueError, match="num_envs"):
        hands.make("button-press", 0)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)


def test_one_and_two_threads_are_bit_identical():
    rng = np.random.default_rng(1)
    acts = [rng.uniform(-1, 1, (4, 4)).astype(np.float32) for _ in range(25)]
    runs = []
    for threads in (1, 2):
        env = hands.make("button-press", 4, size=SIZE, seed=7, threads=threads, episode_steps=10)
        env.reset()
        runs.append(rollout(env, acts))
    assert_same_rollouts(*runs)


def test_results_do_not_depend_on_num_envs():
    rng = np.random.default_rng(2)
    acts = [rng.uniform(-1, 1, (4, 4)).astype(np.float32) for _ in range(12)]
    small = hands.make("button-press", 2, size=SIZE, seed=9, episode_steps=5)
    large = hands.make("button-press", 4, size=SIZE, seed=9, episode_steps=5)
    small.reset()
    large.reset()
    for a in acts:
        o2, r2, _, _, i2 = small.step(a[:2])
        o4, r4, _, _, i4 = large.step(a)
        np.testing.assert_array_equal(r2, r4[:2])
        np.testing.assert_array_equal(o2["proprio"], o4["proprio"][:2])
        np.testing.assert_array_equal(o2["pixels"], o4["pixels"][:2])
        np.testing.assert_array_equal(i2["success"], i4["success"][:2])


def test_reset_with_a_seed_is_a_new_env_of_that_seed():
    rng = np.random.default_rng(3)
    acts = [rng.uniform(-1, 1, (3, 4)).astype(np.float32) for _ in range(8)]
    env = hands.make("button-press", 3, size=SIZE, seed=0, episode_steps=4)
    env.reset()
    rollout(env, acts)
    obs_a, _ = env.reset(seed=11)
    fresh = hands.make("button-press", 3, size=SIZE, seed=11, episode_steps=4)
    obs_b, _ = fresh.reset()
    for k in obs_a:
        np.testing.assert_array_equal(obs_a[k], obs_b[k])
    assert_same_rollouts(rollout(env, acts), rollout(fresh, acts))


def test_fixed_and_evaluation_layouts():
    # layouts="fixed": hands train's evaluation layouts of the split, whatever the seed;
    # layouts="eval": every evaluation distribution's, train first, in one env.
    a = hands.make("button-press", 3, cameras=("3",), size=SIZE, seed=1, layouts="fixed").reset()[0]
    b = hands.make("button-press", 3, cameras=("3",), size=SIZE, seed=2, layouts="fixed").reset()[0]
    test = hands.make("button-press", 3, cameras=("3",), size=SIZE, split="test", layouts="fixed").reset()[0]
    ev = hands.make("button-press", 3, cameras=("3",), size=SIZE, layouts="eval")
    assert ev.num_envs == 6 and ev.distributions == ("train", "test")
    e = ev.reset()[0]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_array_equal(e[k][:3], a[k])
        np.testing.assert_array_equal(e[k][3:], test[k])
    assert not np.array_equal(a["pixels"], test["pixels"])
    with pytest.raises(ValueError, match="layouts"):
        hands.make("button-press", 2, layouts="random")


def test_random_rollout_is_bit_identical_to_hands_run(tmp_path):
    n, steps, seed = 4, 60, 3
    out = tmp_path / "run"
    subprocess.run([hands_binary(), "run", "task=button-press", f"envs={n}", f"steps={steps}",
                    f"size={SIZE}", f"seed={seed}", "cameras=h,3", "threads=1",
                    f"save_npy={out}", f"out={tmp_path / 'grid.png'}"],
                   check=True, capture_output=True)
    actions = np.load(out / "actions.npy")
    rewards = np.load(out / "rewards.npy")
    done = np.load(out / "done.npy")
    assert actions.shape == (steps, n, 4) and rewards.shape == (steps, n)
    env = hands.make("button-press", n, cameras=("h", "3"), size=SIZE, seed=seed, threads=2)
    env.reset()
    for t in range(steps):
        obs, r, term, trunc, _ = env.step(actions[t])
        np.testing.assert_array_equal(r, rewards[t], err_msg=f"rewards at step {t}")
        np.testing.assert_array_equal(term | trunc, done[t].astype(bool), err_msg=f"done at step {t}")
    np.testing.assert_array_equal(obs["pixels"], np.load(out / "pixels.npy"))
    np.testing.assert_array_equal(obs["proprio"], np.load(out / "proprio.npy"))


def test_expert_matches_hands_expert():
    n = 6
    text = subprocess.run([hands_binary(), "expert", "task=button-press", f"episodes={n}", "seed=4"],
                          check=True, capture_output=True, text=True).stdout
    wins_cli = int(re.search(r"(\d+)/%d episodes succeeded" % n, text).group(1))
    env = hands.make("button-press", n, cameras=(), seed=4)
    env.reset()
    won = np.zeros(n, bool)
    over = np.zeros(n, bool)
    for _ in range(env.episode_steps):
        _, _, term, trunc, info = env.step(env.expert_actions())
        won |= info["success"] & ~over
        over |= term | trunc
    assert int(won.sum()) == wins_cli
    assert wins_cli > 0


def test_copies_views_and_their_lifetime():
    env = hands.make("button-press", 2, cameras=("h",), size=SIZE, seed=1, copy=False)
    obs, info = env.reset()
    pixels, proprio = obs["pixels"], obs["proprio"]
    with pytest.raises(ValueError):
        pixels[0, 0, 0, 0, 0] = 1  # read-only
    before = proprio.copy()
    obs2, r, *_ = env.step(np.full((2, 4), 0.7, np.float32))
    assert obs2["proprio"] is proprio  # zero-copy: the same buffer, now the next step's values
    assert not np.array_equal(before, proprio)
    kept = proprio.copy(), pixels.copy(), r.copy()
    env.close()
    with pytest.raises(ValueError, match="closed"):
        env.step(np.zeros((2, 4), np.float32))
    del env, obs, obs2, info
    gc.collect()
    # The views keep the env's buffers alive after the env is gone.
    np.testing.assert_array_equal(proprio, kept[0])
    np.testing.assert_array_equal(pixels, kept[1])
    np.testing.assert_array_equal(r, kept[2])
    # copy=True (the default): the caller's own arrays, untouched by later steps.
    env = hands.make("button-press", 2, cameras=("h",), size=SIZE, seed=1)
    obs, _ = env.reset()
    first = obs["proprio"].copy()
    env.step(np.full((2, 4), 0.7, np.float32))
    np.testing.assert_array_equal(obs["proprio"], first)
    obs["pixels"][0, 0, 0, 0, 0] = 1  # writable


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


TINY = ["seed_frames=160", "eval_every=240", "eval_episodes=4", "episode_steps=20", "envs=2", "batch=8",
        "size=32", "hidden=16", "feature_dim=6", "checkpoint_every=0", "threads=2"]
RUNS = {
    # DrQ-v2 with a VIB (its bottleneck samples even in evaluation), DrQ (SAC), DAC from demos.
    "drqv2": ["task=reach-hard", "agent=h+3+p+vib3", "frames=480", "replay_capacity=800"] + TINY,
    "drq": ["learner=drq", "task=reach-hard", "agent=h+p", "frames=480", "replay_capacity=800"] + TINY,
    "dac": ["learner=dac", "task=cube-grasp", "agent=h", "frames=160", "seed_frames=60", "eval_every=80",
            "eval_episodes=3", "envs=2", "batch=8", "size=32", "hidden=16", "feature_dim=6", "disc_hidden=8",
            "checkpoint_every=0", "threads=2"],
}


@pytest.mark.parametrize("learner", sorted(RUNS))
def test_policy_reproduces_its_runs_evaluation(tmp_path, learner):
    run = tmp_path / "run"
    words = list(RUNS[learner])
    if learner == "dac":
        demos = tmp_path / "cube.demos"
        subprocess.run([hands_binary(), "demos", "task=cube-grasp", "episodes=3", "size=32", f"out={demos}",
                        "seed=4"], check=True, capture_output=True)
        words.append(f"demos={demos}")
    subprocess.run([hands_binary(), "train", *words, f"run_dir={run}"], check=True, capture_output=True)
    policy = hands.Policy(run, threads=1)
    assert policy.learner == learner and policy.size == 32 and policy.eval_index == 2
    result = policy.evaluate(threads=1)
    last = read_csv(run / "eval.csv")[-1]
    assert result["train_success"] == float(last["train_success"])
    assert result["test_success"] == float(last["test_success"])
    episodes = [r for r in read_csv(run / "eval_episodes.csv") if r["frame"] == last["frame"]]
    assert len(episodes) == len(result["reward"]) and len(episodes) >= 6
    # Each episode's return, as the CSV prints it (%.6g): any different action would show.
    assert ["%.6g" % x for x in result["reward"]] == [r["reward"] for r in episodes]
    assert [bool(int(r["success"])) for r in episodes] == result["success"].tolist()
    # Acting on a wrong observation is refused, naming what was wrong.
    env = policy.eval_env()
    obs, info = env.reset()
    with pytest.raises(ValueError, match="pixels: expected shape"):
        policy.act({"pixels": obs["pixels"][:, :, :, :8], "proprio": obs["proprio"]}, info["first"])
    with pytest.raises(ValueError, match="proprio"):
        policy.act({"pixels": obs["pixels"], "proprio": obs["proprio"][:, :2]}, info["first"])
    with pytest.raises(ValueError, match="first=True for every env"):
        policy.act({k: v[:1] for k, v in obs.items()}, False)
    a = policy.act(obs, info["first"])
    assert a.shape == (env.num_envs, 4) and a.dtype == np.float32 and np.abs(a).max() <= 1
    with pytest.raises(RuntimeError, match="config.txt"):
        hands.Policy(tmp_path / "nothing")


def torch_imports() -> bool:
    return subprocess.run([sys.executable, "-c", "import torch"], capture_output=True).returncode == 0


@pytest.mark.skipif(not torch_imports(), reason="torch is not installed (Debian: python3-torch)")
def test_the_pytorch_example_trains_a_few_updates():
    example = pathlib.Path(__file__).resolve().parents[2] / "python" / "examples" / "train_torch.py"
    out = subprocess.run([sys.executable, str(example), "--updates", "10", "--envs", "4", "--size", "32",
                          "--steps", "8", "--episode-steps", "6"], check=True, capture_output=True, text=True)
    assert "update 10:" in out.stdout and out.stdout.strip().endswith("done")


@pytest.mark.skipif(not torch_imports(), reason="torch is not installed (Debian: python3-torch)")
def test_importing_hands_after_torch_is_a_clear_error():
    # Debian's torch loads GLVND's libGL; MuJoCo 2.2 would then render through GLX and exit.
    out = subprocess.run([sys.executable, "-c", "import torch, hands"], capture_output=True, text=True)
    assert out.returncode != 0 and "Import hands first" in out.stderr
    ok = subprocess.run([sys.executable, "-c", "import hands, torch; e = hands.make('reach-hard', 2, size=32); "
                         "print(e.reset()[0]['pixels'].std() > 0)"], capture_output=True, text=True)
    assert ok.returncode == 0 and ok.stdout.strip() == "True", ok.stderr
