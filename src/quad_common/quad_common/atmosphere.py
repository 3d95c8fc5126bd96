"""The ISA standard atmosphere's troposphere: pressure from altitude and back (ROS-free).

One implementation for the simulator's barometer and the EKF that reads it. The International
Standard Atmosphere (ISO 2533:1975; the U.S. Standard Atmosphere 1976 below 11 km, whose
constants these are) takes a linear temperature fall with height from sea-level values:

    T(h) = T0 - L h,        p(h) = P0 (T(h) / T0) ** (g0 M / (R* L))

with P0 = 101325 Pa, T0 = 288.15 K, L = 0.0065 K/m, g0 = 9.80665 m/s^2, M = 0.0289644 kg/mol
and R* = 8.31432 J/(mol K), so the exponent is 5.25588 (the air's specific gas constant
R* / M is 287.053 J/(kg K)). Inverted, the pressure altitude is

    h(p) = (T0 / L) (1 - (p / P0) ** (R* L / (g0 M)))

and the pressure falls with height by dp/dh = -p g0 M / (R* T(h)) = -rho g0: -12.01 Pa/m at
sea level, so 0.1 m of altitude is 1.2 Pa. ``h`` is the geopotential altitude; below 1 km it
differs from the geometric height by less than h^2 / 6.36e6 m (16 cm at 1 km, 1.6 mm at 100 m),
which a barometer's offset (a filter state) takes up with the weather's. gz-sensors' air
pressure sensor uses the same constants (docs/references.md, "Barometer").

Valid in the troposphere: altitudes from -500 m to 11 km (pressures of about 22.6 to 107.5
kPa); outside, the functions raise ValueError.
"""
from __future__ import annotations

import math

#: Sea-level standard pressure [Pa].
P0_PA = 101_325.0
#: Sea-level standard temperature [K].
T0_K = 288.15
#: Temperature lapse rate of the troposphere [K/m].
LAPSE_K_PER_M = 0.0065
#: Standard gravity [m/s^2].
G0_MPS2 = 9.80665
#: Molar mass of dry air [kg/mol].
MOLAR_MASS_KG_PER_MOL = 0.0289644
#: Universal gas constant as the 1976 standard states it [J/(mol K)].
R_STAR_J_PER_MOL_K = 8.31432
#: The exponent g0 M / (R* L) [1]: 5.25588.
EXPONENT = G0_MPS2 * MOLAR_MASS_KG_PER_MOL / (R_STAR_J_PER_MOL_K * LAPSE_K_PER_M)
#: Altitudes the troposphere model covers [m].
MIN_ALTITUDE_M, MAX_ALTITUDE_M = -500.0, 11_000.0


def _checked_altitude(altitude_m: float) -> float:
    h = float(altitude_m)
    if not MIN_ALTITUDE_M <= h <= MAX_ALTITUDE_M:  # NaN fails too
        raise ValueError(f'altitude {altitude_m!r} m is outside the ISA troposphere '
                         f'[{MIN_ALTITUDE_M:g}, {MAX_ALTITUDE_M:g}] m')
    return h


def pressure_pa(altitude_m: float) -> float:
    """The ISA pressure [Pa] at a geopotential altitude [m above mean sea level]."""
    h = _checked_altitude(altitude_m)
    return P0_PA * (1.0 - LAPSE_K_PER_M * h / T0_K) ** EXPONENT


def altitude_m(pressure: float) -> float:
    """The pressure altitude [m above mean sea level] of a pressure [Pa] (ISA)."""
    p = float(pressure)
    if not p > 0.0 or math.isinf(p):
        raise ValueError(f'pressure {pressure!r} Pa is not a positive finite number')
    h = T0_K / LAPSE_K_PER_M * (1.0 - (p / P0_PA) ** (1.0 / EXPONENT))
    return _checked_altitude(h)


def pressure_gradient_pa_per_m(altitude_m: float) -> float:
    """dp/dh [Pa/m] at a geopotential altitude [m]: -rho g0, negative (-12.01 at sea level)."""
    h = _checked_altitude(altitude_m)
    return -pressure_pa(h) * EXPONENT * LAPSE_K_PER_M / (T0_K - LAPSE_K_PER_M * h)
