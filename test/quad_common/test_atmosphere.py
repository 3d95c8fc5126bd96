"""The ISA troposphere (quad_common.atmosphere) against the standard's own table, both ways."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common import atmosphere

#: Pressures of the U.S. Standard Atmosphere 1976 (= ISA below 11 km) at geopotential
#: altitudes [m]: [Pa], as its table prints them.
TABLE = {0.0: 101_325.0, 1000.0: 89_874.6, 2000.0: 79_495.2, 5000.0: 54_019.9,
         11_000.0: 22_632.1, -500.0: 107_477.5}


def test_the_constants_are_the_standards():
    assert atmosphere.EXPONENT == pytest.approx(5.25588, abs=1e-5)
    # the specific gas constant of dry air, R* / M
    assert atmosphere.R_STAR_J_PER_MOL_K / atmosphere.MOLAR_MASS_KG_PER_MOL == pytest.approx(
        287.053, abs=1e-3)


@pytest.mark.parametrize('altitude, pressure', sorted(TABLE.items()))
def test_pressure_is_the_tables_and_back(altitude, pressure):
    assert atmosphere.pressure_pa(altitude) == pytest.approx(pressure, abs=0.06)
    assert atmosphere.altitude_m(atmosphere.pressure_pa(altitude)) == pytest.approx(
        altitude, abs=1e-9)


@pytest.mark.parametrize('altitude', [-400.0, 0.0, 12.5, 3000.0, 10_900.0])
def test_the_gradient_is_the_derivative_and_minus_rho_g(altitude):
    h = 0.01
    numeric = (atmosphere.pressure_pa(altitude + h) - atmosphere.pressure_pa(altitude - h)) / (
        2 * h)
    gradient = atmosphere.pressure_gradient_pa_per_m(altitude)
    assert gradient == pytest.approx(numeric, rel=1e-8)
    temperature = atmosphere.T0_K - atmosphere.LAPSE_K_PER_M * altitude
    rho = atmosphere.pressure_pa(altitude) * atmosphere.MOLAR_MASS_KG_PER_MOL / (
        atmosphere.R_STAR_J_PER_MOL_K * temperature)
    assert gradient == pytest.approx(-rho * atmosphere.G0_MPS2, rel=1e-12)
    if altitude == 0.0:  # 0.1 m of altitude is 1.2 Pa at sea level
        assert gradient == pytest.approx(-12.013, abs=1e-3)


def test_outside_the_troposphere_or_not_a_pressure_is_refused():
    for altitude in (-501.0, 11_001.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='troposphere'):
            atmosphere.pressure_pa(altitude)
        with pytest.raises(ValueError, match='troposphere'):
            atmosphere.pressure_gradient_pa_per_m(altitude)
    for pressure in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='positive finite'):
            atmosphere.altitude_m(pressure)
    for pressure in (10.0, 2e5):  # 36 km up, 1.6 km below sea level
        with pytest.raises(ValueError, match='troposphere'):
            atmosphere.altitude_m(pressure)


def test_pressure_falls_monotonically_over_the_whole_range():
    heights = np.linspace(atmosphere.MIN_ALTITUDE_M, atmosphere.MAX_ALTITUDE_M, 2001)
    pressures = np.array([atmosphere.pressure_pa(h) for h in heights])
    assert (np.diff(pressures) < 0).all()
