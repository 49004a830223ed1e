"""hands: batched MuJoCo manipulation environments with wrist and third-person cameras, their
scripted experts and trained policies, from Python.

    import hands
    envs = hands.make("button-press", 8)              # cameras ("h", "3"), 84 x 84
    obs, info = envs.reset(seed=0)
    obs, reward, terminated, truncated, info = envs.step(envs.expert_actions())

The environments follow Gymnasium's vector API (duck-typed; where Gymnasium imports, the class
is a ``gymnasium.vector.VectorEnv``) with next-step autoreset. Physics, rendering and the
networks run in C++ with the GIL released; docs/python.md describes the semantics.
"""
from __future__ import annotations

import enum
import os
from typing import Any

import numpy as np

from . import _hands

__all__ = ["make", "VectorEnv", "Policy", "Box", "Dict", "AutoresetMode", "task_names"]

try:  # Gymnasium is optional: the same class, and its spaces, where it imports.
    import gymnasium as _gym
    import gymnasium.vector as _gym_vector
except ImportError:  # pragma: no cover - Gymnasium is not packaged by Debian 12
    _gym = None
    _gym_vector = None


def task_names() -> list[str]:
    """Every task ``make`` accepts."""
    return list(_hands.task_names())


# --- spaces ---------------------------------------------------------------------------------

class Box:
    """A box of ``shape`` and ``dtype`` between ``low`` and ``high`` (Gymnasium's ``Box`` without
    Gymnasium: ``shape``, ``dtype``, ``low``, ``high``, ``sample()``, ``contains()``)."""

    def __init__(self, low, high, shape, dtype, seed=None):
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)
        self.low = np.full(self.shape, low, dtype=self.dtype)
        self.high = np.full(self.shape, high, dtype=self.dtype)
        self._rng = np.random.default_rng(seed)

    def seed(self, seed=None):
        self._rng = np.random.default_rng(seed)

    def sample(self):
        if self.dtype.kind == "u":
            return self._rng.integers(self.low, self.high, size=self.shape, endpoint=True, dtype=self.dtype)
        lo = np.where(np.isfinite(self.low), self.low, -1.0)
        hi = np.where(np.isfinite(self.high), self.high, 1.0)
        return self._rng.uniform(lo, hi, size=self.shape).astype(self.dtype)

    def contains(self, x) -> bool:
        x = np.asarray(x)
        return x.shape == self.shape and np.can_cast(x.dtype, self.dtype) and bool(
            np.all(x >= self.low) and np.all(x <= self.high))

    def __repr__(self):
        return f"Box({self.low.flat[0]}, {self.high.flat[0]}, {self.shape}, {self.dtype})"


class Dict:
    """Named spaces (Gymnasium's ``Dict`` without Gymnasium)."""

    def __init__(self, spaces: dict):
        self.spaces = dict(spaces)

    def __getitem__(self, key):
        return self.spaces[key]

    def keys(self):
        return self.spaces.keys()

    def items(self):
        return self.spaces.items()

    def sample(self):
        return {k: s.sample() for k, s in self.spaces.items()}

    def contains(self, x) -> bool:
        return isinstance(x, dict) and x.keys() == self.spaces.keys() and all(
            s.contains(x[k]) for k, s in self.spaces.items())

    def __repr__(self):
        return "Dict(" + ", ".join(f"{k!r}: {s!r}" for k, s in self.spaces.items()) + ")"


def _box(low, high, shape, dtype):
    if _gym is not None:
        return _gym.spaces.Box(low, high, shape, dtype)
    return Box(low, high, shape, dtype)


def _dict(spaces):
    return _gym.spaces.Dict(spaces) if _gym is not None else Dict(spaces)


if _gym_vector is not None and hasattr(_gym_vector, "AutoresetMode"):
    AutoresetMode = _gym_vector.AutoresetMode
else:
    class AutoresetMode(enum.Enum):
        """Gymnasium's ``gymnasium.vector.AutoresetMode`` (the same values)."""
        NEXT_STEP = "NextStep"
        SAME_STEP = "SameStep"
        DISABLED = "Disabled"


_Base = _gym_vector.VectorEnv if _gym_vector is not None else object


# --- the vector environment -------------------------------------------------------------------

class VectorEnv(_Base):
    """``num_envs`` environments of one task stepped together (build it with ``hands.make``).

    Observations are a dict: ``"pixels"`` uint8 ``(N, cams, 3, H, W)`` (channels first, top row
    first; absent with ``cameras=()``) and ``"proprio"`` float32 ``(N, P)``. Actions are float32
    ``(N, A)`` in [-1, 1] (clipped). ``terminated``: the episode ended by the task's own
    termination (success, in the cube suite); ``truncated``: by its time limit.

    Autoreset is next-step (``metadata["autoreset_mode"]``), as EnvPool's and Gymnasium's default:
    the step that ends an episode returns its last observation with terminated or truncated set;
    the next ``step`` resets that env instead of moving it, ignores its action and returns the new
    episode's first observation with reward 0, terminated = truncated = False and
    ``info["first"]`` True.

    ``info``: ``"success"`` (N,) bool, the task's success test after this step;
    ``"episode_success"`` (N,) bool, success at any step of the episode so far; ``"first"`` (N,)
    bool, the observation starts an episode; ``"episode_step"`` (N,) int32.

    With ``copy=True`` (the default) every returned array is the caller's own. With
    ``copy=False`` they are read-only views of the env's own buffers (the batch's and the
    atlas's): no copy at all, but overwritten by the next ``step``/``reset``. A view keeps the
    buffers alive after the env is deleted or closed.
    """

    def __init__(self, core: Any, copy: bool = True):
        self._core = core
        self._copy = bool(copy)
        self.num_envs = core.num_envs
        self.closed = False
        opts = core.options
        self.task = opts.task
        self.cameras = tuple(opts.cameras)
        self.size = opts.size
        self.episode_steps = core.episode_steps
        self.action_repeat = core.action_repeat
        self.distributions = tuple(core.distributions)
        self.render_mode = "rgb_array"
        self.metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}
        n, a, p, c, s = self.num_envs, core.action_dim, core.proprio_dim, core.num_cameras, self.size
        single = {"proprio": _box(-np.inf, np.inf, (p,), np.float32)}
        batched = {"proprio": _box(-np.inf, np.inf, (n, p), np.float32)}
        if c:
            single = {"pixels": _box(0, 255, (c, 3, s, s), np.uint8), **single}
            batched = {"pixels": _box(0, 255, (n, c, 3, s, s), np.uint8), **batched}
        self.single_observation_space = _dict(single)
        self.observation_space = _dict(batched)
        self.single_action_space = _box(-1.0, 1.0, (a,), np.float32)
        self.action_space = _box(-1.0, 1.0, (n, a), np.float32)
        # The env's own buffers, read-only: every result is one of these (or its copy).
        self._views = core.views()
        for v in self._views.values():
            v.setflags(write=False)
        self._obs_keys = [k for k in ("pixels", "proprio") if k in self._views]
        self._info_keys = ("success", "episode_success", "first", "episode_step")

    # Gymnasium's API -----------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts new episodes in every env; returns ``(obs, info)``.

        ``seed``: restart every env's layouts from (seed, env index), so env i's episodes do not
        depend on ``num_envs`` or the thread count; a new env is already seeded by ``make``'s
        ``seed`` (and ``reset()`` without a seed then returns its first observations as they are).
        """
        if options:
            raise ValueError(f"reset: options are not supported (got {sorted(options)})")
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"reset: seed must be a non-negative int (one for all envs), got {seed!r}")
        self._core.reset(None if seed is None else int(seed))
        return self._obs(), self._info()

    def step(self, actions):
        """Steps every env by one agent step (``action_repeat`` env steps); returns
        ``(obs, reward, terminated, truncated, info)``. ``actions``: (N, A), float32 or
        convertible; a NaN, an infinity or a wrong shape raises ``ValueError`` before any env moves.
        """
        self._core.step(actions)
        v = self._views
        if self._copy:
            return (self._obs(), v["reward"].copy(), v["terminated"].copy(), v["truncated"].copy(),
                    self._info())
        return self._obs(), v["reward"], v["terminated"], v["truncated"], self._info()

    def expert_actions(self) -> np.ndarray:
        """The task's scripted expert's actions (N, A) for the current state (as ``hands expert``)."""
        return self._core.expert_actions()

    def render(self) -> np.ndarray:
        """Every env's current camera images as one RGB image (rows: envs, columns: cameras)."""
        return self._core.render()

    def close(self, **kwargs):
        """Further ``step``/``reset`` raise ``ValueError``; memory goes when the env and every
        view of its buffers are gone."""
        self._core.close()
        self.closed = True

    @property
    def unwrapped(self):
        return self

    @property
    def np_random(self):  # Gymnasium's attribute; layouts use the env's own seeded streams
        if not hasattr(self, "_np_random"):
            self._np_random = np.random.default_rng()
        return self._np_random

    def __repr__(self):
        return (f"hands.VectorEnv({self.task!r}, num_envs={self.num_envs}, cameras={self.cameras}, "
                f"size={self.size})")

    # internals -----------------------------------------------------------------------------------

    def _obs(self):
        v = self._views
        if self._copy:
            return {k: v[k].copy() for k in self._obs_keys}
        return {k: v[k] for k in self._obs_keys}

    def _info(self):
        v = self._views
        if self._copy:
            return {k: v[k].copy() for k in self._info_keys}
        return {k: v[k] for k in self._info_keys}


def _cameras(cameras) -> list[str]:
    if isinstance(cameras, str):
        return [c.strip() for c in cameras.split(",") if c.strip()]
    return [str(c) for c in cameras]


def make(task: str, num_envs: int, cameras=("h", "3"), size: int = 84, split: str = "train",
         shift: str = "", seed: int = 0, threads: int = 0, *, copy: bool = True,
         layouts: str = "sampled", episode_steps: int = 0, action_repeat: int = 2,
         contexts: int = 2, eval_index: int = 0) -> VectorEnv:
    """A ``VectorEnv`` of ``num_envs`` envs of ``task`` (``hands.task_names()``).

    cameras: names among "h" (wrist), "3", "3'" (third person), in observation order, or ();
    size: image height and width; split: "train" or "test" layouts; shift: a cube-grasp
    distribution ("" = the split's); seed: env i draws its layouts from the stream (seed, i), as
    ``hands run`` / ``hands train``; threads: oneTBB workers for this env (0 = all cores; results
    never depend on it); copy: return copies (True) or read-only views of the env's buffers;
    layouts: "sampled", "fixed" (env i always resets to ``hands train``'s evaluation layout i of
    the split) or "eval" (``hands train``'s whole evaluation: ``num_envs`` fixed layouts of each
    of the task's evaluation distributions, train first: ``num_envs x len(distributions)`` envs);
    episode_steps: agent steps per episode (0 = the task's); action_repeat: env steps per agent
    step; contexts: render threads (images never depend on it); eval_index: with layouts "fixed"
    or "eval" on a task whose evaluations draw fresh layouts (cube-grasp), the evaluation of a run
    with this seed whose layouts to use (0 = the first).
    """
    for name, value in (("num_envs", num_envs), ("size", size), ("seed", seed), ("threads", threads),
                        ("episode_steps", episode_steps), ("action_repeat", action_repeat),
                        ("contexts", contexts), ("eval_index", eval_index)):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name}: expected an int, got {value!r}")
    if seed < 0:
        raise ValueError(f"seed: must be >= 0, got {seed}")
    o = _hands.EnvOptions()
    o.task = str(task)
    o.num_envs = int(num_envs)
    o.cameras = _cameras(cameras)
    o.size = int(size)
    o.split = str(split)
    o.shift = str(shift)
    o.seed = int(seed)
    o.threads = int(threads)
    o.contexts = int(contexts)
    o.episode_steps = int(episode_steps)
    o.action_repeat = int(action_repeat)
    o.layouts = str(layouts)
    o.eval_index = int(eval_index)
    return VectorEnv(_hands.Env(o), copy=copy)


# --- trained policies -------------------------------------------------------------------------

class Policy:
    """A ``hands train`` run's policy (learner drqv2, drq or dac) from its ``config.txt`` and
    ``checkpoint.bin``, acting as the run's evaluation does: the mean action on frame stacks the
    policy keeps (a stack starts filled with an episode's first observation).

    ``act(obs, first)``: ``obs`` as returned by a ``VectorEnv`` with the policy's ``cameras`` at
    its ``size``; ``first`` (N,) bool (``info["first"]``), or one bool for every env. A call
    where every env is first starts a rollout. VIB agents sample their bottleneck even when
    acting with the mean; their noise is named by (``eval_index``, step of the rollout) as in the
    run's evaluation number ``eval_index`` (default: the checkpoint's last).

    Bit-identity with the run's ``eval.csv`` needs the evaluation's batch: ``eval_env()`` (every
    distribution's fixed layouts in one env, one ``act`` for all of them); ``evaluate()`` runs it.
    """

    def __init__(self, run_dir: str | os.PathLike, threads: int = 0, eval_index: int | None = None):
        self._core = _hands.Policy(os.fspath(run_dir), int(threads), eval_index)
        self.run_dir = os.fspath(run_dir)
        self.config = dict(self._core.config)
        self.cameras = tuple(self._core.cameras)
        self.size = self._core.size
        self.frame_stack = self._core.frame_stack
        self.action_dim = self._core.action_dim
        self.proprio_dim = self._core.proprio_dim
        self.task = self.config["task"]
        self.learner = self.config["learner"]
        self.agent = self.config["agent"]

    @property
    def eval_index(self) -> int:
        return self._core.eval_index

    def act(self, obs: dict, first) -> np.ndarray:
        """Actions (N, A) float32 for the observations ``obs`` ({"pixels", "proprio"})."""
        proprio = obs["proprio"]
        n = np.shape(proprio)[0] if np.ndim(proprio) >= 1 else 0
        first = np.asarray(first, dtype=bool)
        if first.ndim == 0:
            first = np.full((n,), bool(first))
        return self._core.act(obs.get("pixels"), proprio, first)

    def eval_env(self, threads: int = 0, copy: bool = True) -> VectorEnv:
        """The envs the run evaluates on (``layouts="eval"`` with the run's task, shift, seed,
        cameras, size, episode length and action repeat)."""
        c = self.config
        return make(self.task, int(c["eval_episodes"]), cameras=self.cameras or (), size=self.size,
                    shift=c["shift"], seed=int(c["seed"]), threads=threads, copy=copy, layouts="eval",
                    episode_steps=self._core.episode_steps, action_repeat=self._core.action_repeat,
                    eval_index=self.eval_index)

    def evaluate(self, threads: int = 0) -> dict:
        """One episode per evaluation layout, as ``hands train``'s evaluation: returns
        ``train_success`` and ``test_success`` (the mean over the test distributions) and the
        per-episode ``success`` and ``reward`` arrays (distribution-major)."""
        env = self.eval_env(threads=threads)
        obs, info = env.reset()
        n = env.num_envs
        reward = np.zeros(n)
        won = np.zeros(n, dtype=bool)
        over = np.zeros(n, dtype=bool)
        first = np.ones(n, dtype=bool)
        for _ in range(env.episode_steps):
            actions = self.act(obs, first)
            obs, r, terminated, truncated, info = env.step(actions)
            first = np.zeros(n, dtype=bool)  # the evaluation never follows an env into its next episode
            live = ~over
            reward[live] += r[live]
            won[live] = info["episode_success"][live]
            over |= terminated | truncated
        per = n // len(env.distributions)
        rates = [float(won[k * per:(k + 1) * per].mean()) for k in range(len(env.distributions))]
        test = rates[1:]
        env.close()
        return {"train_success": rates[0],
                "test_success": sum(test) / len(test) if test else 0.0,
                "distributions": env.distributions, "success": won, "reward": reward}
