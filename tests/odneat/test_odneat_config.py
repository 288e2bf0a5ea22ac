"""OdneatConfig: the decision table's defaults, validation messages, documentation of every field."""

from __future__ import annotations

import dataclasses
import math

import pytest

import odneat
from odneat import REFERENCE, OdneatConfig


def test_defaults_are_the_decision_table() -> None:
    c = OdneatConfig()
    assert (c.pop_max, c.c_excess, c.c_disjoint, c.c_weight, c.compat_threshold) == (40, 1.0, 1.0, 0.4, 3.0)
    assert (c.p_crossover, c.p_add_link, c.add_link_tries, c.p_add_node) == (0.0, 0.05, 30, 0.08)
    assert (c.p_weight_mutate, c.p_weight_replace, c.weight_perturb, c.weight_range) == (0.8, 0.05, 0.5, 10.0)
    assert (c.e_min, c.e_max, c.e_default, c.maturation_cycles, c.fitness_sample_every) == (
        1e-5,
        1000.0,
        0.01,
        500,
        1,
    )
    assert (c.broadcast_period, c.broadcast_range_m) == (10, math.inf)
    assert (c.tabu, c.tabu_threshold, c.tabu_expiry, c.tabu_capacity) == (True, 1.0, 50, 30)
    assert (c.activation_slope, c.node_bias, c.max_wheel_speed_mps) == (4.9, 1.0, 0.2)
    assert c.add_node_style == "redirect" and c.tabu_expiry_policy == "cycles_since_match"
    quirks = (
        "reference_output_mapping",
        "reference_weight_replace_inverted",
        "inherit_parent_fitness",
        "topological_equality",
        "jbot_eviction_order",
        "reference_mean_normalisation",
        "reference_nan_distance",
        "tabu_add_failed_active",
        "single_species",
    )
    assert all(getattr(c, q) is False for q in quirks)
    assert c.exchange and c.tabu and c.maturation


def test_keyword_only_and_frozen() -> None:
    with pytest.raises(TypeError):
        OdneatConfig(40)  # type: ignore[misc]
    c = OdneatConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.pop_max = 3  # type: ignore[misc]
    assert dataclasses.replace(c, pop_max=3).pop_max == 3


@pytest.mark.parametrize(
    ("kwargs", "exc", "message"),
    [
        ({"pop_max": 0}, ValueError, "OdneatConfig.pop_max must be an int >= 1, got 0"),
        ({"pop_max": 2.5}, TypeError, "OdneatConfig.pop_max must be an int, got 2.5"),
        (
            {"p_crossover": 1.5},
            ValueError,
            r"OdneatConfig.p_crossover must be a probability in \[0, 1\], got 1.5",
        ),
        ({"e_default": 5000.0}, ValueError, r"OdneatConfig.e_default must be a number in \[e_min, e_max\]"),
        ({"e_max": 0.0, "e_default": 0.0}, ValueError, "OdneatConfig.e_max must be a number > e_min"),
        ({"add_node_style": "split"}, ValueError, "OdneatConfig.add_node_style must be one of"),
        ({"tabu_expiry_policy": "never"}, ValueError, "OdneatConfig.tabu_expiry_policy must be one of"),
        ({"exchange": 1}, TypeError, "OdneatConfig.exchange must be a bool, got 1"),
        ({"c_weight": float("nan")}, ValueError, "OdneatConfig.c_weight must not be NaN"),
        ({"weight_range": math.inf}, ValueError, "OdneatConfig.weight_range must be finite"),
        (
            {"compat_threshold": 0.0},
            ValueError,
            "OdneatConfig.compat_threshold must be a number > 0, got 0.0",
        ),
        ({"maturation_cycles": -1}, ValueError, "OdneatConfig.maturation_cycles must be an int >= 0, got -1"),
    ],
)
def test_validation_names_field_and_allowed_values(kwargs: dict, exc: type, message: str) -> None:
    with pytest.raises(exc, match=message):
        OdneatConfig(**kwargs)


def _doc_default(value: object) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def test_docstring_documents_every_field_with_its_default() -> None:
    doc = OdneatConfig.__doc__ or ""
    for f in dataclasses.fields(OdneatConfig):
        assert f"{f.name} ({_doc_default(f.default)})" in doc, f.name


def test_package_docstring_lists_every_switch() -> None:
    doc = odneat.__doc__ or ""
    assert "Silva" in doc and "ALIFE" in doc and "23(3)" in doc
    for f in dataclasses.fields(OdneatConfig):
        if f.type == "bool":
            assert f"``{f.name}``" in doc, f.name


def test_reference_preset_switches_quirks_on() -> None:
    assert REFERENCE.reference_weight_replace_inverted and REFERENCE.inherit_parent_fitness
    assert REFERENCE.topological_equality and REFERENCE.reference_output_mapping and not REFERENCE.tabu


def test_maturation_ablation_zeroes_the_period() -> None:
    assert OdneatConfig(maturation=False).effective_maturation_cycles == 0
    assert OdneatConfig().effective_maturation_cycles == 500
