"""Every field of every config dataclass is checked at construction: type (integers are
integers and not bools, numbers are real and finite, tuples have their length), range, one
ValueError line naming the class and the field; what is accepted is kept as plain Python
values (so a config hashes, compares, pickles and serialises as the defaults do)."""

import dataclasses
import json
import math
import pickle
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjcorridor as mjc
from mjcorridor.config import (
    INT_MAX,
    PHYSICS_PRESETS,
    CorridorSampling,
    EnvConfig,
    Limits,
    ObservationConfig,
    ObstacleConfig,
    PhysicsConfig,
    Rewards,
    SpawnConfig,
    TrafficConfig,
)

NAN, INF = float("nan"), float("inf")
CLASSES = (Limits, CorridorSampling, Rewards, ObservationConfig, SpawnConfig, PhysicsConfig,
           ObstacleConfig, TrafficConfig)

REAL_POSITIVE = [0.0, -1.0, NAN, INF, True, "1", None, 1 + 2j]
REAL_NON_NEGATIVE = [-0.1, NAN, -INF, INF, False, "0", None]
INTEGER_POSITIVE = [0, -1, 2.5, 3.0, True, "2", None, INT_MAX + 1, 10 ** 400]
BAD = {
    Limits: {"dt": REAL_POSITIVE, "v_max": REAL_POSITIVE, "a_max": REAL_POSITIVE,
             "d_safe": REAL_POSITIVE, "t_max": INTEGER_POSITIVE},
    CorridorSampling: {name: REAL_POSITIVE for name in ("radius", "l_min", "dl", "major_min",
                                                        "major_max", "altitude")},
    Rewards: {name: [NAN, INF, -INF, True, "1", None, 10 ** 400]
              for name in ("arrival", "exit", "breach", "collision", "time", "liability",
                           "obstacle")},
    ObservationConfig: {"sensing_radius": REAL_POSITIVE, "max_neighbors": INTEGER_POSITIVE,
                        "obstacle_slots": [-1, 7, 1.5, True, None],
                        "lookahead": [1, 0, "yes", None], "token_types": [1, "no", None],
                        **{name: REAL_POSITIVE for name in ("position_scale", "radius_scale",
                                                            "major_scale", "length_scale")}},
    SpawnConfig: {**{name: REAL_POSITIVE for name in ("spacing", "margin", "depth",
                                                      "layer_gap")},
                  "max_layers": INTEGER_POSITIVE},
    PhysicsConfig: {"timestep": REAL_POSITIVE[:-2], "substeps": INTEGER_POSITIVE[:-3],
                    "integrator": ["rk4", 4, ["RK4"]], "mass": REAL_POSITIVE[:-2],
                    "lag": REAL_NON_NEGATIVE[:-1], "drag": REAL_NON_NEGATIVE,
                    "wind": [(NAN, 0.0, 0.0), (0.0, INF, 0.0), ("a", 0, 0), (1.0, 2.0),
                             (1.0, 2.0, 3.0, 4.0), 5.0, "abc", None, np.zeros((3, 3)),
                             (True, 0.0, 0.0)],
                    "threads": [-1, 1.5, True, "2", None], "body": ["drone", None, 1],
                    "max_thrust": [0.0, -1.0, NAN, INF, True, "1"],
                    "max_tilt": [0.0, 90.0, -5.0, NAN, True, "30", None],
                    "body_drag": REAL_NON_NEGATIVE, "rotor_drag": REAL_NON_NEGATIVE},
    ObstacleConfig: {"static": [-1, 1.5, True, None], "mobile": [-1, 2.0, False, "1"],
                     **{name: REAL_NON_NEGATIVE for name in ("radius", "clearance", "jitter",
                                                             "speed_min", "speed_max",
                                                             "margin")}},
    TrafficConfig: {"schedule": ["burst", None, 1], "size": INTEGER_POSITIVE,
                    "interval": INTEGER_POSITIVE, "rate": REAL_POSITIVE,
                    "continuous": [1, 0, "true", None], "horizon": INTEGER_POSITIVE},
}
CASES = [(cls, name, value) for cls, table in BAD.items() for name, values in table.items()
         for value in values]


def test_the_table_covers_every_field_of_every_config_class():
    for cls in CLASSES:
        assert set(BAD[cls]) == {f.name for f in dataclasses.fields(cls)}, cls.__name__


@pytest.mark.parametrize("cls, name, value", CASES,
                         ids=[f"{c.__name__}.{n}={' '.join(repr(v).split())}"[:60]
                              for c, n, v in CASES])
def test_a_bad_field_is_one_value_error_line_naming_class_and_field(cls, name, value):
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must ") as err:
        cls(**{name: value})
    assert "\n" not in str(err.value) and len(str(err.value)) < 250


@pytest.mark.parametrize("kwargs, message", [
    ({"wind": (NAN, 0.0, 0.0)}, r"^PhysicsConfig.wind must be 3 finite numbers"),
    ({"wind": ("a", 0, 0)}, r"^PhysicsConfig.wind must be 3 finite numbers .*got \('a', 0, 0\)"),
    ({"drag": INF}, r"^PhysicsConfig.drag must be a non-negative number, got inf$"),
    ({"lag": NAN}, r"^PhysicsConfig.lag must be a non-negative number, got nan$"),
    ({"substeps": 2.5}, r"^PhysicsConfig.substeps must be an integer >= 1, got 2.5$"),
])
def test_the_physics_fields_of_the_issue_are_refused_at_construction(kwargs, message):
    """Non-finite wind, drag or lag used to fly every UAV into NaN ("breached"), substeps=2.5
    to fail later as a TypeError, and a text wind component named no field."""
    with pytest.raises(ValueError, match=message):
        PhysicsConfig(**kwargs)


def test_a_fractional_token_budget_is_refused_at_construction_not_at_the_first_reset():
    with pytest.raises(ValueError, match=r"^ObservationConfig.max_neighbors must be an integer "
                                         r">= 1, got 2.5$"):
        ObservationConfig(max_neighbors=2.5)


@pytest.mark.parametrize("kwargs, message", [
    ({"major_min": 2.0}, r"^CorridorSampling.major_min must be above radius = 2.0"),
    ({"major_max": 4.0, "major_min": 4.5, "radius": 1.0},
     r"^CorridorSampling.major_max must be >= major_min = 4.5, got 4.0$"),
])
def test_torus_radii_are_checked_against_each_other(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CorridorSampling(**kwargs)


def test_env_config_sections_and_spawn_spacing_are_checked_in_one_line():
    with pytest.raises(ValueError, match=r"^EnvConfig.physics must be a PhysicsConfig, got 'x'$"):
        EnvConfig(physics="x")
    with pytest.raises(ValueError, match=r"^SpawnConfig.spacing \(0.3\) must exceed "
                                         r"Limits.d_safe \(0.4\)$"):
        EnvConfig(spawn=SpawnConfig(spacing=0.3))


def test_numpy_and_other_real_numbers_are_accepted_as_plain_python_values():
    limits = Limits(dt=np.float32(0.5), t_max=np.int64(40), v_max=Fraction(3, 2))
    assert type(limits.dt) is float and limits.dt == 0.5
    assert type(limits.t_max) is int and limits.t_max == 40
    assert type(limits.v_max) is float and limits.v_max == 1.5
    physics = PhysicsConfig(wind=np.array([1, 2, 3]), substeps=np.int32(20), drag=np.float64(0))
    assert physics.wind == (1.0, 2.0, 3.0) and all(type(w) is float for w in physics.wind)
    assert type(physics.substeps) is int and type(physics.drag) is float
    config = EnvConfig(limits=limits, physics=physics,
                       observation=ObservationConfig(max_neighbors=np.int16(4)))
    json.dumps(dataclasses.asdict(config))                # plain values serialise
    assert pickle.loads(pickle.dumps(config)) == config
    assert hash(config.physics) == hash(dataclasses.replace(config.physics))


def test_plain_values_are_kept_as_given():
    """Ints in float fields stay ints: reprs (and the fingerprints of eval results taken
    from them) are those of before the checks."""
    limits = Limits(dt=1, v_max=2)
    assert repr(limits) == "Limits(dt=1, v_max=2, a_max=0.3, d_safe=0.4, t_max=1000)"
    assert repr(EnvConfig()) == repr(dataclasses.replace(EnvConfig()))


@pytest.mark.parametrize("name", PHYSICS_PRESETS)
def test_presets_and_scenarios_still_construct(name):
    preset = PhysicsConfig.preset(name)
    assert dataclasses.replace(preset) == preset
    for scenario in mjc.SCENARIOS:
        config = mjc.scenario(scenario).config
        assert dataclasses.replace(config, physics=preset).physics == preset


FIELD_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8),
    st.sampled_from(["RK4", "Euler", "point", "quadrotor", "waves", "poisson", "together"]),
    st.tuples(st.floats(), st.floats(), st.floats()),
    st.lists(st.one_of(st.integers(), st.floats(), st.text(max_size=2)), max_size=4),
    st.complex_numbers(), st.fractions())


def _plain(value) -> bool:
    if isinstance(value, bool | str) or value is None:
        return True
    if isinstance(value, tuple):
        return all(_plain(v) for v in value)
    return type(value) in (int, float) and math.isfinite(value)


@settings(max_examples=400, deadline=None)
@given(cls=st.sampled_from(CLASSES), data=st.data())
def test_any_field_value_either_builds_a_plain_config_or_is_one_line_naming_the_field(cls,
                                                                                       data):
    name = data.draw(st.sampled_from([f.name for f in dataclasses.fields(cls)]))
    value = data.draw(FIELD_VALUES)
    try:
        config = cls(**{name: value})
    except ValueError as err:
        message = str(err)
        assert message.startswith(f"{cls.__name__}.") or message.startswith(f"{cls.__name__}:")
        assert "\n" not in message
        return
    assert all(_plain(getattr(config, f.name)) for f in dataclasses.fields(config))
    assert hash(config) == hash(dataclasses.replace(config))
