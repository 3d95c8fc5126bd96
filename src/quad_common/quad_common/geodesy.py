"""WGS-84 geodesy, ROS-free: geodetic <-> ECEF <-> local ENU (the ``map`` frame), vectorized.

Three coordinate systems, all in SI units:

- geodetic: latitude and longitude [deg] on the WGS-84 ellipsoid and the height above that
  ellipsoid [m] (what ``sensor_msgs/NavSatFix`` carries; not the height above mean sea level);
- ECEF: Earth-centred, Earth-fixed Cartesian coordinates [m] (x through latitude 0, longitude 0;
  z through the north pole);
- local ENU: east, north, up [m] from a geodetic origin, the axes of the tangent plane there.
  REP 105's ``map`` frame is this frame about the map file's ``lat0, lon0`` (height 0 unless
  given), so a point's ENU coordinates are its ``map`` coordinates.

Every conversion is exact to floating-point rounding (no flat-Earth approximation): forward by the
closed-form ellipsoid formulas, back by Vermeille's closed-form inversion (H. Vermeille,
"Direct transformation from geocentric coordinates to geodetic coordinates", Journal of Geodesy
76 (2002) 451-454), valid everywhere except within about 43 km of the Earth's centre. A round trip
through ENU returns the input to about 1e-8 m. Inputs broadcast like numpy arrays: a point is
the last axis of length 3, so ``(3,)`` gives one point and ``(N, 3)`` gives N.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: WGS-84 semi-major axis [m] (NIMA TR8350.2, table 3.1).
WGS84_A_M = 6378137.0
#: WGS-84 flattening (NIMA TR8350.2, table 3.1).
WGS84_F = 1.0 / 298.257223563
#: WGS-84 first eccentricity squared.
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: WGS-84 semi-minor axis [m].
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)

ArrayLike = float | Sequence[float] | np.ndarray


def prime_vertical_radius_m(lat_deg: ArrayLike) -> np.ndarray:
    """Radius of curvature in the prime vertical N at a latitude [deg] -> [m]."""
    sin_lat = np.sin(np.radians(np.asarray(lat_deg, dtype=float)))
    return WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)


def meridian_radius_m(lat_deg: ArrayLike) -> np.ndarray:
    """Radius of curvature of the meridian M at a latitude [deg] -> [m]."""
    sin_lat = np.sin(np.radians(np.asarray(lat_deg, dtype=float)))
    return WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * sin_lat * sin_lat) ** 1.5


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike = 0.0
                     ) -> np.ndarray:
    """Geodetic latitude, longitude [deg] and ellipsoidal height [m] -> ECEF [m], shape (..., 3).

    The three inputs broadcast against each other.
    """
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    alt = np.asarray(alt_m, dtype=float)
    sin_lat, cos_lat = np.sin(lat), np.cos(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    x = (n + alt) * cos_lat * np.cos(lon)
    y = (n + alt) * cos_lat * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + alt) * sin_lat
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(p_ecef: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF [m], shape (..., 3) -> geodetic (lat [deg], lon [deg], ellipsoidal height [m]).

    Vermeille's closed form (see the module docstring); each output has shape ``(...)``.
    Raises ValueError for a point within 43 km of the Earth's centre, where it does not apply.
    """
    p = np.asarray(p_ecef, dtype=float)
    if p.shape[-1:] != (3,):
        raise ValueError(f'p_ecef must have shape (..., 3), got {p.shape}')
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    e4 = WGS84_E2 * WGS84_E2
    rho2 = x * x + y * y
    rho = np.sqrt(rho2)
    pp = rho2 / (WGS84_A_M * WGS84_A_M)
    q = (1.0 - WGS84_E2) / (WGS84_A_M * WGS84_A_M) * z * z
    r = (pp + q - e4) / 6.0
    if np.any(r <= 0.0):
        raise ValueError('ecef_to_geodetic: a point lies within 43 km of the Earth\'s centre, '
                         'where the closed-form inversion does not apply')
    s = e4 * pp * q / (4.0 * r ** 3)
    t = np.cbrt(1.0 + s + np.sqrt(s * (2.0 + s)))
    u = r * (1.0 + t + 1.0 / t)
    v = np.sqrt(u * u + e4 * q)
    w = WGS84_E2 * (u + v - q) / (2.0 * v)
    k = np.sqrt(u + v + w * w) - w
    d = k * rho / (k + WGS84_E2)
    hyp = np.sqrt(d * d + z * z)
    lat = 2.0 * np.arctan2(z, d + hyp)
    alt = (k + WGS84_E2 - 1.0) / k * hyp
    lon = np.arctan2(y, x)
    return np.degrees(lat), np.degrees(lon), alt


def ecef_to_enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rotation matrix R_EN_ECEF (3, 3) taking an ECEF vector into ENU axes at (lat, lon) [deg].

    Its rows are the east, north and up unit vectors expressed in ECEF; its transpose takes ENU
    vectors (velocities, for instance) to ECEF.
    """
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    sin_lon, cos_lon = math.sin(lon), math.cos(lon)
    return np.array([[-sin_lon, cos_lon, 0.0],
                     [-sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat],
                     [cos_lat * cos_lon, cos_lat * sin_lon, sin_lat]])


def _finite_number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f'LocalFrame.{name} must be a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f'LocalFrame.{name} must be finite, got {value!r}')
    return number


class LocalFrame:
    """The local ENU frame (REP 105 ``map``) about a geodetic origin.

    ``lat0_deg``, ``lon0_deg`` [deg] and ``alt0_m`` [m above the WGS-84 ellipsoid] are the
    geodetic coordinates of the ENU origin; x points east, y north and z up (along the ellipsoid
    normal) there. Immutable.
    """

    __slots__ = ('_lat0_deg', '_lon0_deg', '_alt0_m', '_origin_ecef', '_R_EN_ECEF')

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float = 0.0) -> None:
        lat0 = _finite_number('lat0_deg', lat0_deg)
        lon0 = _finite_number('lon0_deg', lon0_deg)
        alt0 = _finite_number('alt0_m', alt0_m)
        if not -90.0 <= lat0 <= 90.0:
            raise ValueError(f'LocalFrame.lat0_deg must be in [-90, 90], got {lat0_deg!r}')
        if not -180.0 <= lon0 <= 180.0:
            raise ValueError(f'LocalFrame.lon0_deg must be in [-180, 180], got {lon0_deg!r}')
        object.__setattr__(self, '_lat0_deg', lat0)
        object.__setattr__(self, '_lon0_deg', lon0)
        object.__setattr__(self, '_alt0_m', alt0)
        object.__setattr__(self, '_origin_ecef', geodetic_to_ecef(lat0, lon0, alt0))
        rotation = ecef_to_enu_rotation(lat0, lon0)
        rotation.flags.writeable = False
        object.__setattr__(self, '_R_EN_ECEF', rotation)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError('LocalFrame is immutable')

    def __repr__(self) -> str:
        return (f'LocalFrame(lat0_deg={self._lat0_deg!r}, lon0_deg={self._lon0_deg!r}, '
                f'alt0_m={self._alt0_m!r})')

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LocalFrame):
            return NotImplemented
        return ((self._lat0_deg, self._lon0_deg, self._alt0_m)
                == (other._lat0_deg, other._lon0_deg, other._alt0_m))

    def __hash__(self) -> int:
        return hash((self._lat0_deg, self._lon0_deg, self._alt0_m))

    @property
    def lat0_deg(self) -> float:
        """Geodetic latitude of the origin [deg]."""
        return self._lat0_deg

    @property
    def lon0_deg(self) -> float:
        """Geodetic longitude of the origin [deg]."""
        return self._lon0_deg

    @property
    def alt0_m(self) -> float:
        """Height of the origin above the WGS-84 ellipsoid [m]."""
        return self._alt0_m

    @property
    def origin_ecef(self) -> np.ndarray:
        """The origin in ECEF [m], shape (3,) (a copy)."""
        return self._origin_ecef.copy()

    @property
    def R_EN_ECEF(self) -> np.ndarray:
        """Rotation (3, 3) taking ECEF vectors into this frame's ENU axes (read-only)."""
        return self._R_EN_ECEF

    def ecef_to_enu(self, p_ecef: ArrayLike) -> np.ndarray:
        """ECEF points [m], shape (..., 3) -> ENU points [m; map], same shape."""
        p = np.asarray(p_ecef, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f'p_ecef must have shape (..., 3), got {p.shape}')
        return (p - self._origin_ecef) @ self._R_EN_ECEF.T

    def enu_to_ecef(self, p_enu: ArrayLike) -> np.ndarray:
        """ENU points [m; map], shape (..., 3) -> ECEF points [m], same shape."""
        p = np.asarray(p_enu, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f'p_enu must have shape (..., 3), got {p.shape}')
        return p @ self._R_EN_ECEF + self._origin_ecef

    def enu_to_geodetic(self, p_enu: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU points [m; map], shape (..., 3) -> (lat [deg], lon [deg], ellipsoidal height [m]).

        Each output has shape ``p_enu.shape[:-1]`` (0-d arrays for a single point).
        """
        return ecef_to_geodetic(self.enu_to_ecef(p_enu))

    def geodetic_to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike,
                        alt_m: ArrayLike = 0.0) -> np.ndarray:
        """Geodetic lat, lon [deg] and ellipsoidal height [m] -> ENU [m; map], shape (..., 3).

        The three inputs broadcast against each other; ``(N,)`` inputs give ``(N, 3)``.
        """
        return self.ecef_to_enu(geodetic_to_ecef(lat_deg, lon_deg, alt_m))

    def enu_vector_to_ecef(self, v_enu: ArrayLike) -> np.ndarray:
        """Rotate free vectors (velocities [m/s], ...) from ENU axes to ECEF axes, (..., 3)."""
        return np.asarray(v_enu, dtype=float) @ self._R_EN_ECEF

    def ecef_vector_to_enu(self, v_ecef: ArrayLike) -> np.ndarray:
        """Rotate free vectors from ECEF axes to this frame's ENU axes, (..., 3)."""
        return np.asarray(v_ecef, dtype=float) @ self._R_EN_ECEF.T
