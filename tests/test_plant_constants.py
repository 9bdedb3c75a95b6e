"""The plants' parameters default to the Plant package's constants (one source for g and the
identified cart): no plant states a number of its own."""
from __future__ import annotations

import re

import pytest
from fmpy import read_model_description

from ip3d.paths import SOURCE_ROOT

PACKAGE = SOURCE_ROOT / "modelica" / "InvertedPendulum3D" / "Plant"
DEFAULTS = {"g": "gravity", "a_x": "cart_pole_x", "b_x": "cart_gain_x", "a_y": "cart_pole_y", "b_y": "cart_gain_y",
            "l": "rod_length", "V_max": "drive_limit"}


def _constants() -> dict:
    text = (PACKAGE / "package.mo").read_text(encoding="utf-8")
    return {name: float(value) for name, value in re.findall(r"constant [\w.]+(?:\([^)]*\))? (\w+) = ([\d.eE+-]+)", text)}


@pytest.mark.parametrize("plant", ["Rig", "Cart", "RigWithEndStops"])
def test_the_plants_take_their_defaults_from_the_package(fmu_paths, plant):
    constants = _constants()
    source = (PACKAGE / f"{plant}.mo").read_text(encoding="utf-8")
    starts = {v.name: v.start for v in read_model_description(str(fmu_paths[plant])).modelVariables}
    checked = 0
    for parameter, constant in DEFAULTS.items():
        if parameter not in starts:
            continue
        assert re.search(rf"\b{parameter}(\([^)]*\))? = Plant\.{constant}\b", source), (plant, parameter)
        assert float(starts[parameter]) == constants[constant], (plant, parameter)
        checked += 1
    assert checked >= 4
