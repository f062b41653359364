"""``cavenav.CaveEnv``: one cavenav environment as a ``gymnasium.Env``."""

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from cavenav import _cavenav

#: The actions, in the paper's order (``Discrete(3)``).
ACTIONS = ("forward", "left", "right")
#: ``info["outcome"]`` by the native outcome code.
OUTCOMES = ("running", "goal", "crash", "timeout")


def observation_space(native):
    """The observation space: ``camera`` (uint8 image), ``lidar`` (ranges / max range), and
    each sensor plugin's feature by its registered name (float32 unbounded, or uint8)."""
    entries = {
        "camera": spaces.Box(0, 255, native.camera_shape, np.uint8),
        "lidar": spaces.Box(0.0, 1.0, (native.lidar_rays,), np.float32),
    }
    for name, shape, dtype in native.plugin_features:
        if dtype == "u8":
            entries[name] = spaces.Box(0, 255, tuple(shape), np.uint8)
        else:
            entries[name] = spaces.Box(-np.inf, np.inf, tuple(shape), np.float32)
    return spaces.Dict(entries)


def draw_master_seed(rng):
    """A master seed from a numpy generator (for a reset without a seed)."""
    return int(rng.integers(0, 2**63 - 1))


class CaveEnv(gym.Env):
    """A robot in a 2-D cave, a 20-ray LiDAR and a 64x64 camera, looking for the goal.

    Episodes are those of ``cavenav eval``: ``reset(seed=S, options={"episode": i})`` starts
    episode ``i`` of the suite under master seed ``S`` (same map, start, goal). A reset
    without a seed runs the next episode index under the same master seed (a first reset
    without one draws the master seed from ``np_random``).

    Args:
        suite: ``test1``, ``test2``, ``test3``, ``random``, ``caves``, ``approach``, or the path
            of a map file (``.txt``/``.png``).
        preset: a built-in preset (``paper``) or a TOML file.
        render_mode: ``None`` or ``"rgb_array"`` (camera beside the top-down view).
        reward_goal, reward_crash: added on reaching the goal / touching a wall (+1 / -1).
        reward_step: added on every step (0; a negative value is a per-step cost).
        sensors: ``cpu``, ``gpu`` or ``auto`` (None: the preset's backend; same readings).
        plugins: sensor plugins to add by name: ``"beacon"`` (the example beacon, observed as
            ``obs["beacon"]``), ``"memory"`` (the map memory's egocentric crop, ``obs["memory"]``,
            uint8 32 x 32 x 4: wall, free, visited, goal; the preset's ``[memory]`` settings).
        render_size: height in pixels of a rendered frame.
        expert_labels: label every state with the teacher's action (``info``'s
            ``expert_action``); False skips the teacher's decision, for learners that do not
            use it (with random actions and the expert, about a quarter of a step's time).
        teacher: who labels: ``"expert"`` (the paper's scripted expert) or ``"explorer"`` (the
            exploring expert, which plans on the agent's own map memory; a step costs more).

    ``terminated`` is true on the goal or a crash, ``truncated`` at the suite's step limit.
    ``info``: ``outcome`` (``running``/``goal``/``crash``/``timeout``), ``steps``, ``pose``
    (x, y in cells, heading in degrees), ``expert_action`` (the scripted expert's action in
    this state: DAgger labels; absent without ``expert_labels``), ``episode``, ``episode_seed``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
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
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self._config = dict(
            sensors=sensors,
            reward_goal=reward_goal,
            reward_crash=reward_crash,
            reward_step=reward_step,
            plugins=[str(p) for p in plugins],
            expert_labels=bool(expert_labels),
            teacher=str(teacher),
        )
        self._preset = preset
        self._native = _cavenav.Envs(1, preset, **self._config)
        self._suite = suite
        self.max_steps = self._native.max_steps(suite)
        self.observation_space = observation_space(self._native)
        self.action_space = spaces.Discrete(3)
        self._master = None
        self._episode = -1

    def reset(self, *, seed=None, options=None):
        """Starts an episode. ``options``: ``suite`` or ``map`` (a map file), ``episode``
        (index), ``preset`` (a preset name or file: rebuilds the environment)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"suite", "map", "episode", "preset"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}: use suite, map, episode, preset")
        if "suite" in options and "map" in options:
            raise ValueError("give either the `suite` or the `map` option, not both")
        if "preset" in options and options["preset"] != self._preset:
            self._native = _cavenav.Envs(1, options["preset"], **self._config)
            self._preset = options["preset"]
        suite = options.get("map", options.get("suite", self._suite))
        self.max_steps = self._native.max_steps(str(suite))
        self._suite = str(suite)
        if seed is not None:
            self._master = int(seed)
            self._episode = -1
        elif self._master is None:
            self._master = draw_master_seed(self.np_random)
        episode = options.get("episode", self._episode + 1)
        if int(episode) < 0:
            raise ValueError(f"the episode index must be at least 0, not {episode}")
        self._episode = int(episode)
        return self._native.reset_one(self._suite, self._master, self._episode)

    def step(self, action):
        if type(action) is not int and not isinstance(action, np.integer):
            value = np.asarray(action)
            if value.shape != () or not np.issubdtype(value.dtype, np.integer):
                raise ValueError(f"the action must be an integer 0, 1 or 2, not {action!r}")
        return self._native.step_one(int(action))

    def render(self):
        if self.render_mode == "rgb_array":
            return self._native.render(0, self.render_size)
        return None

    @property
    def suite(self):
        """The suite (or map file) of the current episode."""
        return self._suite

    @property
    def master_seed(self):
        """The master seed of the current episode (``cavenav eval --seed``)."""
        return self._master
