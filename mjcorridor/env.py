"""CorridorParallelEnv: the PettingZoo ParallelEnv view of a one-world CorridorBatch."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .batch import FLYING, STATUS_NAMES, TIMEOUT, WAITING, CorridorBatch
from .config import EnvConfig
from .observations import SELF_DIM, token_dim
from .routes import Route

RENDER_MODES = ("human", "rgb_array")


def agent_name(i: int) -> str:
    return f"uav_{i}"


class CorridorParallelEnv(ParallelEnv):
    """N UAVs flying one route; agents ``uav_0 .. uav_{N-1}`` leave ``agents`` when they end.

    Observation per agent: Dict(self (20,), neighbors (K, 7, or 10 with token type flags),
    mask (K,) int8 1 = real token). ``scenario=`` names a preset (mjcorridor.scenarios).
    Action per agent: Box [0, 1]^3 -> (rho, theta, phi) as docs/design.md section 4.
    ``env.batch`` is the underlying CorridorBatch (B = 1) with its read-only state.

    Traffic (``config.traffic``, docs/design.md section 14): with waves or poisson
    departures every agent is in ``agents`` from the reset on; one that waits to depart has
    ``infos[agent]["status"] == "waiting"``, an all-zero observation (no corridor kind
    flag, no tokens), reward 0 and its action is ignored (it must still be given, as for
    every live agent); it leaves ``agents`` when its flight ends, or, never having departed,
    when the episode reaches T_max. Each agent flies once: continuous flow (slots
    recycled into new flights) is a feature of CorridorBatch, the trainer and the evaluator,
    and is refused here.

    Safety (``config.safety``, docs/safety.md): with a filter, each step flies its safe
    actions and ``infos[agent]`` also holds ``safety_changed``, ``safety_correction``,
    ``safety_infeasible`` and ``safety_recovering``.

    Rendering draws what the MP4s of eval/render_rollout.py show (UAV colours by
    ``color_by``: render.COLOR_BY, None = by destination on a corridor network
    (``route="net-merge"``), by status on a route; the last render.TRAIL_STEPS steps as
    trails, camera "overview" or "tracking"):
    ``render_mode="rgb_array"``: ``env.render()`` returns a frame of ``render_size``;
    ``render_mode="human"``: a live MuJoCo viewer window, opened at the first reset, updated
    by every reset and step at ``metadata["render_fps"]`` and closed by ``close()``
    (``render()`` returns None). Without a display, "human" raises render.NoDisplayError
    (one line naming "rgb_array") here, at construction. MuJoCo's viewer shows one window
    per process: while another env's (or viewer's) window is open, the reset that would
    open a second raises render.WindowOpenError (one line), state unchanged.
    """

    metadata = {"name": "mjcorridor_v0", "render_modes": list(RENDER_MODES), "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, route: str | int | Route | None = None, num_uavs: int = 5,
                 mode: str = "kinematic", render_mode: str | None = None, seed: int | None = None,
                 config: EnvConfig | None = None, test: bool | None = None,
                 difficulty: float = 1.0, scene: str | Path | None = None,
                 render_size: tuple[int, int] = (640, 480), camera: str = "overview",
                 scenario: str | None = None, color_by: str | None = None):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, "
                             f"got {render_mode!r}")
        self.batch = CorridorBatch(1, num_uavs, route, mode, seed, config, test, difficulty,
                                   auto_reset=False, scene=scene, scenario=scenario)
        if self.batch.config.traffic.continuous:
            raise ValueError("the PettingZoo env flies each agent once: TrafficConfig("
                             "continuous=True) is for CorridorBatch, the trainer and evaluate")
        self.render_mode = render_mode
        self.render_size, self.camera, self.color_by = render_size, camera, color_by
        self._renderer = None          # FrameRenderer (rgb_array) or LiveViewer (human)
        self._history: list[tuple[np.ndarray, np.ndarray]] = []   # trails, newest last
        self._shown = -1               # human: the state (counter) the window shows
        self._states = 0
        if render_mode is not None:
            from . import names, render
            if camera not in names.CAMERAS:
                raise ValueError(f"camera must be one of {names.CAMERAS}, got {camera!r}")
            if color_by is not None and color_by not in render.COLOR_BY:
                raise ValueError(f"color_by must be None or one of {render.COLOR_BY}, "
                                 f"got {color_by!r}")
            if not (isinstance(render_size, tuple | list) and len(render_size) == 2
                    and all(isinstance(v, int | np.integer) and not isinstance(v, bool)
                            and v >= 1 for v in render_size)):
                raise ValueError(f"render_size must be (width, height), two integers >= 1, "
                                 f"got {render_size!r}")
            self._trail_steps = render.TRAIL_STEPS
            if render_mode == "human":
                render.require_display()
                self._pacer = render.FramePacer(self.metadata["render_fps"])
        self.possible_agents = [agent_name(i) for i in range(num_uavs)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        k = self.batch.config.observation.max_neighbors
        obs_space = spaces.Dict({
            "self": spaces.Box(-np.inf, np.inf, (SELF_DIM,), np.float32),
            "neighbors": spaces.Box(-np.inf, np.inf,
                                    (k, token_dim(self.batch.config.observation)), np.float32),
            "mask": spaces.MultiBinary(k),
        })
        act_space = spaces.Box(0.0, 1.0, (3,), np.float32)
        self._obs_spaces = {a: obs_space for a in self.possible_agents}
        self._act_spaces = {a: act_space for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Space:
        """The observation space of `agent` (the same object each call)."""
        return self._obs_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Space:
        """The action space of `agent` (the same object each call)."""
        return self._act_spaces[self._known(agent)]

    def _known(self, agent) -> str:
        """`agent` if it is one of possible_agents, else a one-line ValueError."""
        try:
            if agent in self._index:
                return agent
        except TypeError:                  # unhashable: no agent name either
            pass
        raise ValueError(f"unknown agent {agent!r} (agents are uav_0..uav_"
                         f"{len(self.possible_agents) - 1})")

    def _split(self, obs: dict[str, np.ndarray], agents: list[str]) -> dict[str, dict]:
        return {a: {k: v[0, self._index[a]].copy() for k, v in obs.items()} for a in agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start a new episode (a new route unless the env was built on a fixed one).

        seed: reseeds the env's RNG (None: go on with it). options: the env takes no reset
        options and ignores them; the argument exists because the PettingZoo API has it
        (its ``parallel_api_test`` passes a non-empty dict, so they are not refused).
        Returns (observations, infos) for every agent. render_mode="human" opens its window
        at the first reset (and the first after close()); while another window of the
        process is open that reset raises render.WindowOpenError, state unchanged.
        """
        if self.render_mode == "human" and self._renderer is None:
            from .render import require_no_window
            require_no_window()
        obs, _ = self.batch.reset(seed)
        self.agents = list(self.possible_agents)
        status = self.batch.status[0]
        infos = {a: {"status": STATUS_NAMES[status[self._index[a]]]} for a in self.agents}
        if self.render_mode is not None:
            self._history.clear()
            self._remember()
        return self._split(obs, self.agents), infos

    def step(self, actions: dict[str, np.ndarray]):
        """Step with one action per agent of ``agents`` (a dict: name -> 3 numbers in [0, 1]).

        Bad input raises one line, state unchanged: TypeError for actions that are not a
        dict or an action that is not numbers, ValueError for an unknown, ended or missing
        agent, a wrong shape, or an action of a flying UAV outside [0, 1] or not finite.

        ``agents`` follows the batch's status. An agent that ``env.batch.set_state`` (or
        ``load_state_dict``) ended since the last step is in this step's results once more,
        with reward 0 and its termination set (its truncation for status timeout), and
        leaves ``agents``; the episode ends when no agent is left. An agent flies once: a
        UAV set flying again after it left ``agents`` is refused (ValueError) at the next
        step; reset() starts a new episode.
        """
        if not self.agents:
            raise RuntimeError("no live agents (before the first reset, or all have ended): "
                               "call reset()")
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict of agent name -> 3 numbers, got "
                            f"{type(actions).__name__}")
        for a in actions:
            self._known(a)
        live = set(self.agents)
        ended = [a for a in actions if a not in live]
        if ended:
            raise ValueError(f"agent {ended[0]!r} has ended and takes no action")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent {missing[0]!r}")
        status = self.batch.status[0]
        revived = [a for a in self.possible_agents if a not in live
                   and status[self._index[a]] == FLYING]
        if revived:
            raise ValueError(f"{revived[0]} flies again after it ended (env.batch.set_state or "
                             f"load_state_dict): an agent flies once per episode; set an end "
                             f"status or reset()")
        batch_actions = np.zeros((1, len(self.possible_agents), 3))
        for a, act in actions.items():
            batch_actions[0, self._index[a]] = _action_row(a, act)
        obs, rew, term, trunc, info = self.batch.step(batch_actions)
        acting = self.agents
        status = info["status"][0]
        live = (status == FLYING) | (status == WAITING)
        term = term[0] | (~live & (status != TIMEOUT))     # also those ended by a set
        trunc = trunc[0] | (status == TIMEOUT)
        terms = info["reward_terms"]
        out_obs = self._split(obs, acting)
        rewards = {a: float(rew[0, self._index[a]]) for a in acting}
        terminations = {a: bool(term[self._index[a]]) for a in acting}
        truncations = {a: bool(trunc[self._index[a]]) for a in acting}
        infos = {a: {"status": STATUS_NAMES[status[self._index[a]]],
                     "reward_terms": {k: float(v[0, self._index[a]]) for k, v in terms.items()}}
                 for a in acting}
        for a, agent_info in infos.items():   # the safety filter's intervention, if any
            for k, v in info.get("safety", {}).items():
                agent_info[f"safety_{k}"] = v[0, self._index[a]].item()
        self.agents = [a for a in acting if live[self._index[a]]]
        if self.render_mode is not None:
            self._remember()
        return out_obs, rewards, terminations, truncations, infos

    def _remember(self) -> None:
        """Keep the state just reached for the trails (rendering modes only); in human
        mode, show it."""
        self._history.append((self.batch.positions[0].copy(),
                              self.batch.obstacle_positions[0].copy()))
        del self._history[:-self._trail_steps - 1]
        self._states += 1
        if self.render_mode == "human":
            self.render()

    def _state(self) -> dict:
        """The FrameRenderer.frame / LiveViewer.show arguments of the current state."""
        if not self._history:   # render() before the first reset
            self._history.append((self.batch.positions[0].copy(),
                                  self.batch.obstacle_positions[0].copy()))
        past = self._history[:-1]
        trail = np.stack([p for p, _ in past]) if past else None
        obstacles = self.batch.obstacle_positions[0]
        return dict(positions=self.batch.positions[0], status=self.batch.status[0],
                    attitudes=self.batch.attitudes[0], trail=trail, route=self._layout(),
                    destinations=self.batch.destinations[0], paths=self.batch.path_index[0],
                    obstacles=obstacles if obstacles.shape[0] else None,
                    obstacle_trail=(np.stack([o for _, o in past])
                                    if past and obstacles.shape[0] else None))

    def _layout(self):
        """What the renderer draws: the world's corridor network, or its route."""
        from .render import layout_of
        return layout_of(self.batch)

    def render(self) -> np.ndarray | None:
        """rgb_array: an RGB frame (H, W, 3) uint8 of the current state. human: show the
        current state in the window (reset and step already do; a state is shown once, at
        most render_fps times a second) and return None. None: nothing."""
        if self.render_mode is None:
            return None
        if self.render_mode == "human":
            return self._render_human()
        if self._renderer is None:
            from .render import FrameRenderer
            width, height = self.render_size
            self._renderer = FrameRenderer(self._layout(), self.batch.num_uavs,
                                           self.batch.config, width, height, self.camera,
                                           self.color_by)
        return self._renderer.frame(**self._state())

    def _render_human(self) -> None:
        if self._renderer is None:
            from .render import LiveViewer
            self._renderer = LiveViewer(self._layout(), self.batch.num_uavs,
                                        self.batch.config, self.camera,
                                        color_by=self.color_by)
        elif not self._renderer.is_running():
            return None       # closed by its user: the simulation goes on without it
        if self._shown == self._states:
            self._renderer.show(**self._state())     # the same state again: no wait
            return None
        self._pacer.wait()
        self._renderer.show(**self._state())
        self._shown = self._states
        return None

    def close(self) -> None:
        """Free the renderer: the GL context (rgb_array) or the window and its thread
        (human). The env can go on; a later render opens a new one."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            self._shown = -1


def _action_row(agent: str, action) -> np.ndarray:
    """One agent's action as a float (3,) array; TypeError / ValueError (one line) if not."""
    if action is None or isinstance(action, str | bytes | Mapping):
        raise TypeError(f"action of {agent} must be 3 numbers, got {type(action).__name__}")
    try:
        row = np.asarray(action)
        real = row.dtype.kind not in "cb"      # complex or boolean: refused, not cast
        if real:
            row = row.astype(np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"action of {agent} must be 3 numbers, got "
                        f"{type(action).__name__}") from None
    if not real:
        raise TypeError(f"action of {agent} must be 3 real numbers, got dtype {row.dtype}")
    if row.shape != (3,):
        raise ValueError(f"action of {agent} must have shape (3,), got {row.shape}")
    return row


def parallel_env(**kwargs) -> CorridorParallelEnv:
    """Build a CorridorParallelEnv; see its signature for the arguments."""
    return CorridorParallelEnv(**kwargs)
