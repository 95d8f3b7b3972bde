"""mjcorridor: multi-UAV coordination in 3D air corridors (kinematic and MuJoCo physics)."""

from .batch import (
    ARRIVED,
    BREACHED,
    COLLIDED,
    FLYING,
    OBSTACLE,
    STATUS_NAMES,
    TIMEOUT,
    WAITING,
    CorridorBatch,
)
from .config import (
    CorridorSampling,
    EnvConfig,
    Limits,
    ObservationConfig,
    ObstacleConfig,
    PhysicsConfig,
    Rewards,
    SafetyConfig,
    SpawnConfig,
    TrafficConfig,
)
from .env import CorridorParallelEnv, parallel_env
from .evaluate import EvalResult, evaluate
from .geometry import Cylinder, PartialTorus
from .networks import (
    LAYOUTS,
    Network,
    PackedNetworks,
    RandomNetworks,
    assign_paths,
    make_network,
    network,
)
from .policies import Policy, ScriptedPolicy, load_policy
from .routes import Route, make_route
from .safety import SafePolicy, SafetyFilter, SafetyResult
from .scenarios import SCENARIOS, Scenario, scenario

__version__ = "0.1.0"
"""The release: pyproject.toml's version (tests/test_train_runs.py checks that they agree)."""

__all__ = [
    "ARRIVED", "BREACHED", "COLLIDED", "FLYING", "OBSTACLE", "SCENARIOS", "STATUS_NAMES",
    "TIMEOUT", "CorridorBatch", "CorridorParallelEnv", "CorridorSampling", "Cylinder",
    "EnvConfig", "EvalResult", "Limits", "ObservationConfig", "ObstacleConfig", "PartialTorus",
    "PhysicsConfig", "Policy", "Rewards", "Route", "SafePolicy", "SafetyConfig",
    "SafetyFilter", "SafetyResult", "Scenario", "ScriptedPolicy", "SpawnConfig",
    "TrafficConfig", "WAITING", "evaluate", "load_policy", "make_route", "parallel_env", "scenario",
    "LAYOUTS", "Network", "PackedNetworks", "RandomNetworks", "assign_paths", "make_network",
    "network", "__version__",
]
