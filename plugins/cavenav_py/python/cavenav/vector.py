"""``cavenav.VectorCaveEnv``: N cavenav environments in one native App, as a
``gymnasium.vector.VectorEnv``."""

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from cavenav import _cavenav
from cavenav.env import OUTCOMES, draw_master_seed, observation_space

_OUTCOMES = np.array(OUTCOMES, dtype=object)


class VectorCaveEnv(gym.vector.VectorEnv):
    """``num_envs`` environments stepped together by one native call, the GIL released.

    Seeding: ``reset(seed=S)`` gives environment ``k`` episodes ``k, k + N, k + 2N, ...`` of
    the suite under master seed ``S``, so N environments together run the episodes
    ``cavenav eval --seed S`` runs, whatever N; a list of seeds gives environment ``k``
    master seed ``seed[k]`` and episodes ``0, 1, 2, ...``. ``options``: ``suite`` or ``map``,
    ``episode`` (the first index, default 0) and ``reset_mask`` (reset only those).

    Autoreset: ``AutoresetMode.NEXT_STEP`` (Gymnasium 1.x's default): the step that ends an
    episode returns its last observation with ``terminated`` or ``truncated``; the next step
    ignores that environment's action, starts its next episode and returns its first
    observation with reward 0 and both flags false.

    Observations are batched numpy arrays, ``camera`` ``(N, 64, 64, 3)`` uint8 and ``lidar``
    ``(N, 20)`` float32; ``info`` holds arrays ``outcome``, ``steps``, ``pose``,
    ``expert_action`` (absent without ``expert_labels``), ``episode``, ``episode_seed`` (each
    with its ``_name`` mask, as Gymnasium's vector info does; ``_outcome`` marks the
    environments whose episode ended).
    Other arguments: as ``CaveEnv``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs=1,
        suite="test1",
        preset="paper",
        render_mode=None,
        reward_goal=1.0,
        reward_crash=-1.0,
        reward_step=0.0,
        sensors=None,
        render_size=256,
        plugins=(),
        expert_labels=True,
        teacher="expert",
    ):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be at least 1, not {num_envs}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self._native = _cavenav.Envs(
            self.num_envs,
            preset,
            sensors=sensors,
            reward_goal=reward_goal,
            reward_crash=reward_crash,
            reward_step=reward_step,
            plugins=[str(p) for p in plugins],
            expert_labels=bool(expert_labels),
            teacher=str(teacher),
        )
        self._suite = str(suite)
        self.max_steps = self._native.max_steps(self._suite)
        self.single_observation_space = observation_space(self._native)
        self.single_action_space = spaces.Discrete(3)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._np_random, self._np_random_seed = seeding.np_random()
        self._masters = None
        self._episodes = np.full(self.num_envs, -1, dtype=np.int64)
        self._strides = np.full(self.num_envs, self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._all = np.ones(self.num_envs, dtype=bool)

    def _unpack(self, arrays):
        camera, lidar, reward, terminated, truncated, outcome, steps, pose, expert, episode, seed, plugins = arrays
        ended = outcome != 0
        info = {
            "outcome": _OUTCOMES[outcome],
            "_outcome": ended,
            "steps": steps,
            "_steps": self._all,
            "pose": pose,
            "_pose": self._all,
            "episode": episode,
            "_episode": self._all,
            "episode_seed": seed,
            "_episode_seed": self._all,
        }
        if expert is not None:
            info["expert_action"] = expert
            info["_expert_action"] = self._all
        return {"camera": camera, "lidar": lidar, **plugins}, reward, terminated, truncated, info

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        unknown = set(options) - {"suite", "map", "episode", "reset_mask"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}: use suite, map, episode, reset_mask")
        if "suite" in options and "map" in options:
            raise ValueError("give either the `suite` or the `map` option, not both")
        n = self.num_envs
        mask = np.asarray(options.get("reset_mask", self._all), dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"reset_mask must have shape ({n},), not {mask.shape}")
        first = int(options.get("episode", 0))
        if first < 0:
            raise ValueError(f"the episode index must be at least 0, not {first}")
        suite = str(options.get("map", options.get("suite", self._suite)))
        self.max_steps = self._native.max_steps(suite)
        self._suite = suite
        many = isinstance(seed, (list, tuple, np.ndarray))
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(None if many else int(seed))
        if many:
            if len(seed) != n:
                raise ValueError(f"give one seed per environment ({n}), not {len(seed)}")
            self._masters = np.array([int(s) for s in seed], dtype=np.uint64)
            self._episodes = np.full(n, first, dtype=np.int64)
            self._strides = np.ones(n, dtype=np.int64)
        elif seed is not None or self._masters is None or "episode" in options:
            master = int(seed) if seed is not None else (
                int(self._masters[0]) if self._masters is not None else draw_master_seed(self._np_random)
            )
            self._masters = np.full(n, master, dtype=np.uint64)
            self._episodes = first + np.arange(n, dtype=np.int64)
            self._strides = np.full(n, n, dtype=np.int64)
        else:
            self._episodes = np.where(mask, self._episodes + self._strides, self._episodes)
        slots = np.flatnonzero(mask)
        arrays = self._native.reset(
            slots.tolist(), suite, self._masters[slots].tolist(), self._episodes[slots].tolist()
        )
        self._autoreset = np.where(mask, False, self._autoreset)
        obs, _, _, _, info = self._unpack(arrays)
        return obs, info

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(
                f"expected an array of {self.num_envs} actions (one per environment), got shape {actions.shape}"
            )
        if actions.dtype.kind not in "iu":  # signed or unsigned integers
            raise ValueError(f"actions must be integers 0, 1 or 2, not {actions.dtype}")
        if self._masters is None:
            raise RuntimeError("call reset() before step()")
        actions = actions.astype(np.int64, copy=False)
        if self._autoreset.any():
            slots = np.flatnonzero(self._autoreset)
            self._episodes[slots] += self._strides[slots]
            arrays = self._native.step(
                actions,
                slots.tolist(),
                self._suite,
                self._masters[slots].tolist(),
                self._episodes[slots].tolist(),
            )
        else:
            arrays = self._native.step(actions)
        obs, reward, terminated, truncated, info = self._unpack(arrays)
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, info

    def render(self):
        """The frames of every environment, a tuple of ``(height, width, 3)`` arrays."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._native.render(k, self.render_size) for k in range(self.num_envs))
