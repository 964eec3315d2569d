"""The swarm configuration: the spec's defaults, TOML, and every validation rule."""

from __future__ import annotations

import dataclasses
import warnings

import pytest

from finken.errors import FinkenError
from finken.swarm import (
    AttractionRepulsionConfig,
    SwarmConfig,
    SwarmConfigWarning,
    config_keys,
    config_to_dict,
    load_config,
    prepare_config,
    with_value,
)

#: Our options beside the spec's floor rule, off (the spec's rule) by default.
OUR_FLOOR_OPTIONS = {"tilt_compensation": False, "cone_half_angle": 45.0}
#: The spec's prepareConfig defaults, as docs/original-model.md lists them (and our options, off).
SPEC_DEFAULTS = {
    "height": {"value": 2.4, "stability_range": 0.2},
    "pid": {
        "x": {"p": 2.0, "i": 0.0, "d": 4.0},
        "y": {"p": 2.0, "i": 0.0, "d": 4.0},
        "z": {"p": 6.0, "i": 0.0, "d": 8.0},
    },
    "pitch": {"min": -10.0, "max": 10.0, "default": 0.0},
    "roll": {"min": -10.0, "max": 10.0, "default": 0.0},
    "throttle": {"min": 0.0, "max": 100.0, "default": 50.0},
    "floor_detection": {"difference_range": 0.15, **OUR_FLOOR_OPTIONS},
    "readings": {"max_distance": None},  # ours: all readings, as the spec
    "wall_detection": {"difference_range": 0.05, "yaw_change_required_interval": 15},
    "random_position": {
        "update_interval": 20,
        "object_detected_factor": 3.0,
        "no_object_detected_factor": 6.0,
    },
    "attraction_repulsion": {"a": 1.0, "b": 4.0, "c": 1.5, "w_cohesion": 0.8, "w_target": 0.2},
}


def error_of(mapping) -> str:
    with pytest.raises(FinkenError) as info:
        prepare_config(mapping)
    return str(info.value)


# --------------------------------------------------------------------------- defaults


@pytest.mark.parametrize("mapping", [None, {}])
def test_defaults_are_exactly_the_spec(mapping):
    cfg = prepare_config(mapping)
    assert config_to_dict(cfg) == SPEC_DEFAULTS
    assert cfg == SwarmConfig()
    assert isinstance(cfg.random_position.update_interval, int)
    assert isinstance(cfg.wall_detection.yaw_change_required_interval, int)
    assert isinstance(cfg.pid.z.p, float)


def test_typed_access():
    cfg = prepare_config()
    assert cfg.height.value == 2.4
    assert (cfg.pid.z.p, cfg.pid.z.i, cfg.pid.z.d) == (6.0, 0.0, 8.0)
    assert (cfg.throttle.min, cfg.throttle.max, cfg.throttle.default) == (0.0, 100.0, 50.0)
    assert cfg.attraction_repulsion.w_target == 0.2


def test_config_keys_lists_every_leaf():
    keys = config_keys()
    assert len(keys) == 34  # 2 height + 9 pid + 9 limits + 3 floor + 1 readings + 2 wall + 3 random + 5 a/r
    assert keys[0] == "height.value" and keys[-1] == "attraction_repulsion.w_target"


def test_missing_keys_keep_defaults_and_ints_become_floats():
    cfg = prepare_config({"height": {"value": 2}, "pid": {"x": {"d": 5}}})
    assert cfg.height.value == 2.0 and isinstance(cfg.height.value, float)
    assert cfg.height.stability_range == 0.2
    assert (cfg.pid.x.p, cfg.pid.x.i, cfg.pid.x.d) == (2.0, 0.0, 5.0)
    assert cfg.pid.y.d == 4.0


def test_dotted_keys_are_accepted():
    cfg = prepare_config({"attraction_repulsion.a": 2.0, "attraction_repulsion.b": 5})
    assert (cfg.attraction_repulsion.a, cfg.attraction_repulsion.b) == (2.0, 5.0)


def test_a_key_given_twice_is_an_error():
    message = error_of({"height.value": 1.0, "height": {"value": 2.0}})
    assert "height.value" in message and "twice" in message


def test_integral_float_interval_is_accepted():
    cfg = prepare_config({"random_position": {"update_interval": 10.0}})
    assert cfg.random_position.update_interval == 10
    assert isinstance(cfg.random_position.update_interval, int)


# --------------------------------------------------------------------------- aliases


def test_spec_camel_case_aliases():
    cfg = prepare_config({"attraction_repulsion": {"wCohesion": 0.6, "wTarget": 0.4}})
    assert cfg.attraction_repulsion.w_cohesion == 0.6
    assert cfg.attraction_repulsion.w_target == 0.4
    # Output always uses the canonical names.
    assert "wTarget" not in config_to_dict(cfg)["attraction_repulsion"]


def test_alias_and_canonical_name_together_is_an_error():
    message = error_of({"attraction_repulsion": {"wTarget": 0.2, "w_target": 0.2}})
    assert "attraction_repulsion.w_target" in message and "twice" in message


# --------------------------------------------------------------------------- unknown keys


@pytest.mark.parametrize(
    ("mapping", "unknown", "nearest"),
    [
        ({"hieght": {"value": 2.0}}, "hieght", "height"),
        ({"attraction_repulsion": {"cc": 1.0}}, "attraction_repulsion.cc", "attraction_repulsion.c"),
        ({"pid": {"x": {"q": 1.0}}}, "pid.x.q", "pid.x.p"),
        (
            {"random_position": {"interval": 5}},
            "random_position.interval",
            "random_position.update_interval",
        ),
        (
            {"attraction_repulsion": {"wcohesion": 0.8}},
            "attraction_repulsion.wcohesion",
            "attraction_repulsion.w_cohesion",
        ),
    ],
)
def test_unknown_key_names_key_and_nearest(mapping, unknown, nearest):
    message = error_of(mapping)
    assert f"unknown configuration key {unknown} " in message
    assert f"did you mean {nearest}?" in message


# --------------------------------------------------------------------------- wrong values


@pytest.mark.parametrize(
    ("mapping", "expected"),
    [
        ({"height": {"value": "2.4"}}, "height.value = '2.4' must be a number"),
        ({"height": {"value": True}}, "height.value = True must be a number"),
        ({"pid": {"z": {"p": None}}}, "pid.z.p = None must be a number"),
        ({"height": {"value": float("nan")}}, "height.value = nan must be a finite number"),
        ({"throttle": {"max": float("inf")}}, "throttle.max = inf must be a finite number"),
        ({"height": 2.4}, "height = 2.4 must be a table"),
        ({"pid": {"x": 2.0}}, "pid.x = 2 must be a table"),
        ({"pitch": {"min": 20}}, "pitch.min = 20 must not be greater than max = 10"),
        ({"roll": {"min": 1, "max": -1}}, "roll.min = 1 must not be greater than max = -1"),
        ({"throttle": {"default": 120}}, "throttle.default = 120 must lie within [min, max] = [0, 100]"),
        ({"pitch": {"default": -10.5}}, "pitch.default = -10.5 must lie within [min, max] = [-10, 10]"),
        ({"attraction_repulsion": {"b": 0.5}}, "attraction_repulsion.b = 0.5 must be greater than a = 1"),
        ({"attraction_repulsion": {"b": 1.0}}, "attraction_repulsion.b = 1 must be greater than a = 1"),
        ({"attraction_repulsion": {"c": 0}}, "attraction_repulsion.c = 0 must be greater than 0"),
        ({"attraction_repulsion": {"c": -1.5}}, "attraction_repulsion.c = -1.5 must be greater than 0"),
        ({"attraction_repulsion": {"a": 0}}, "attraction_repulsion.a = 0 must be greater than 0"),
        (
            {"random_position": {"update_interval": 0}},
            "random_position.update_interval = 0 must be an integer of at least 1",
        ),
        (
            {"wall_detection": {"yaw_change_required_interval": 0}},
            "wall_detection.yaw_change_required_interval = 0 must be an integer of at least 1",
        ),
        (
            {"random_position": {"update_interval": 2.5}},
            "random_position.update_interval = 2.5 must be an integer of at least 1",
        ),
        (
            {"random_position": {"update_interval": "20"}},
            "random_position.update_interval = '20' must be an integer of at least 1",
        ),
        (
            {"floor_detection": {"difference_range": -0.1}},
            "floor_detection.difference_range = -0.1 must not be negative",
        ),
        ({"pid": {"y": {"d": -4}}}, "pid.y.d = -4 must not be negative"),
    ],
)
def test_bad_values_name_key_value_and_rule(mapping, expected):
    assert expected in error_of(mapping)


def test_not_a_mapping_is_an_error():
    assert "must be a table" in error_of([("height", 2.0)])


def test_constructing_a_config_directly_validates_it_too():
    with pytest.raises(FinkenError, match=r"attraction_repulsion\.b = 0\.5 must be greater than a = 1"):
        SwarmConfig(attraction_repulsion=AttractionRepulsionConfig(b=0.5))


# --------------------------------------------------------------------------- the weights


def test_weights_not_summing_to_one_warn_but_load():
    with pytest.warns(SwarmConfigWarning, match=r"w_cohesion \+ w_target = 0\.8 \+ 0\.3 = 1\.1"):
        cfg = prepare_config({"attraction_repulsion": {"wTarget": 0.3}})
    assert cfg.attraction_repulsion.w_target == 0.3


def test_weights_summing_to_one_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        prepare_config()
        prepare_config({"attraction_repulsion": {"w_cohesion": 0.7, "w_target": 0.3}})  # 1.0 ± 1 ulp


# --------------------------------------------------------------------------- dicts and updates


def test_dict_round_trip():
    cfg = prepare_config({"height": {"value": 1.5}, "attraction_repulsion": {"c": 4.0}})
    data = config_to_dict(cfg)
    assert data["height"]["value"] == 1.5
    assert prepare_config(data) == cfg
    data["height"]["value"] = 9.0  # a plain copy: changing it leaves cfg alone
    assert cfg.height.value == 1.5


def test_with_value_returns_a_new_validated_config():
    cfg = prepare_config()
    new = with_value(cfg, "attraction_repulsion.a", 2.0)
    assert new.attraction_repulsion.a == 2.0
    assert cfg.attraction_repulsion.a == 1.0
    assert dataclasses.replace(new.attraction_repulsion, a=1.0) == cfg.attraction_repulsion
    assert new.height == cfg.height


def test_with_value_keeps_earlier_changes():
    cfg = with_value(prepare_config(), "height.value", 1.5)
    cfg = with_value(cfg, "pid.x.p", 3)
    assert (cfg.height.value, cfg.pid.x.p) == (1.5, 3.0)


def test_with_value_accepts_aliases():
    cfg = with_value(prepare_config(), "attraction_repulsion.wCohesion", 0.8)
    assert cfg.attraction_repulsion.w_cohesion == 0.8


def test_with_value_validates():
    cfg = prepare_config()
    with pytest.raises(FinkenError, match=r"attraction_repulsion\.b = 0\.5 must be greater than a = 1"):
        with_value(cfg, "attraction_repulsion.b", 0.5)
    with pytest.raises(FinkenError, match=r"attraction_repulsion\.b = 4 must be greater than a = 6"):
        with_value(cfg, "attraction_repulsion.a", 6.0)  # b = 4 stays, so b <= a now
    with pytest.raises(FinkenError, match=r"did you mean attraction_repulsion\.c\?"):
        with_value(cfg, "attraction_repulsion.cc", 1.0)


def test_with_value_b_rule_message_uses_current_b():
    cfg = with_value(prepare_config(), "attraction_repulsion.b", 5.0)
    with pytest.raises(FinkenError, match=r"b = 5 must be greater than a = 6"):
        with_value(cfg, "attraction_repulsion.a", 6.0)


# --------------------------------------------------------------------------- TOML


def test_toml_loads_the_same_tree(tmp_path):
    path = tmp_path / "swarm.toml"
    path.write_text(
        """
[height]
value = 1.5

[pid.z]
p = 5
d = 7.5

[random_position]
update_interval = 10

[attraction_repulsion]
wCohesion = 0.6
wTarget = 0.4
"""
    )
    cfg = load_config(path)
    expected = prepare_config(
        {
            "height": {"value": 1.5},
            "pid": {"z": {"p": 5, "d": 7.5}},
            "random_position": {"update_interval": 10},
            "attraction_repulsion": {"w_cohesion": 0.6, "w_target": 0.4},
        }
    )
    assert cfg == expected
    assert cfg.height.stability_range == 0.2  # untouched keys keep the spec's defaults


def test_empty_toml_is_the_defaults(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("")
    assert load_config(path) == prepare_config()


def test_missing_toml_names_the_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(FinkenError, match=r"nope\.toml"):
        load_config(path)


def test_directory_is_unreadable_and_named(tmp_path):
    with pytest.raises(FinkenError, match="cannot read swarm configuration file"):
        load_config(tmp_path)


def test_invalid_toml_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[height\nvalue = 2.4\n")
    with pytest.raises(FinkenError, match=r"broken\.toml is not valid TOML"):
        load_config(path)


def test_bad_value_in_toml_names_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[attraction_repulsion]\nb = 0.5\n")
    with pytest.raises(FinkenError) as info:
        load_config(path)
    assert "bad.toml" in str(info.value)
    assert "attraction_repulsion.b = 0.5 must be greater than a = 1" in str(info.value)


def test_unknown_key_in_toml(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[wall_detection]\ndiference_range = 0.1\n")
    with pytest.raises(
        FinkenError, match=r"wall_detection\.diference_range .*did you mean wall_detection\.difference_range\?"
    ):
        load_config(path)
