"""WGS-84 geodesy: known values, exact round trips over a 2 km map, the local ENU frame."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.geodesy import (
    WGS84_A_M,
    WGS84_B_M,
    WGS84_E2,
    LocalFrame,
    ecef_to_geodetic,
    geodetic_to_ecef,
    meridian_radius_m,
    prime_vertical_radius_m,
)
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG

# Origins: FCND's San Francisco map, Svalbard (high latitude), near the pole, Sydney (south,
# east), and one whose 2 km map straddles the antimeridian.
ORIGINS = [
    (DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG, 0.0),
    (78.2232, 15.6267, 0.0),
    (89.9, -45.0, 10.0),
    (-33.8568, 151.2153, 25.0),
    (0.0, 179.9995, -30.0),
]
ROUND_TRIP_TOL_M = 1e-6  # the acceptance is 1 cm; the exact formulas do far better


def _map_points(altitudes_m: tuple[float, ...] = (-50.0, 0.0, 100.0, 500.0, 1000.0)
                ) -> np.ndarray:
    """A 41 x 41 grid over a 2 km x 2 km map at each altitude, shape (N, 3) [m; ENU]."""
    side = np.linspace(-1000.0, 1000.0, 41)
    east, north, up = np.meshgrid(side, side, np.asarray(altitudes_m), indexing='ij')
    return np.stack([east.ravel(), north.ravel(), up.ravel()], axis=1)


def test_ecef_known_values():
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A_M, 0.0, 0.0])
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 100.0), [0.0, WGS84_A_M + 100.0, 0.0],
                               atol=1e-8)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), [0.0, 0.0, WGS84_B_M], atol=1e-8)
    np.testing.assert_allclose(geodetic_to_ecef(-90.0, 0.0, 5.0), [0.0, 0.0, -WGS84_B_M - 5.0],
                               atol=1e-8)
    assert WGS84_B_M == pytest.approx(6356752.314245, abs=1e-6)  # NIMA TR8350.2
    # 45 deg: x = z / (1 - e2) on the ellipsoid, from the normal's slope
    x, _, z = geodetic_to_ecef(45.0, 0.0, 0.0)
    assert x * (1.0 - WGS84_E2) == pytest.approx(z, rel=1e-14)


@pytest.mark.parametrize(('p_ecef', 'expected'), [
    ((WGS84_A_M, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, WGS84_B_M + 10.0), (90.0, 0.0, 10.0)),
    ((0.0, 0.0, -WGS84_B_M), (-90.0, 0.0, 0.0)),
    ((-WGS84_A_M - 1000.0, 0.0, 0.0), (0.0, 180.0, 1000.0)),
    ((0.0, -WGS84_A_M, 0.0), (0.0, -90.0, 0.0)),
])
def test_ecef_to_geodetic_known_values(p_ecef, expected):
    lat, lon, alt = ecef_to_geodetic(p_ecef)
    assert float(lat) == pytest.approx(expected[0], abs=1e-12)
    assert float(lon) == pytest.approx(expected[1], abs=1e-12)
    assert float(alt) == pytest.approx(expected[2], abs=1e-8)


def test_geodetic_ecef_round_trip_worldwide():
    rng = np.random.default_rng(3)
    lat = rng.uniform(-90.0, 90.0, 20000)
    lon = rng.uniform(-180.0, 180.0, 20000)
    alt = rng.uniform(-10e3, 100e3, 20000)
    p = geodetic_to_ecef(lat, lon, alt)
    lat2, lon2, alt2 = ecef_to_geodetic(p)
    assert lat2.shape == (20000,)
    # compare as positions: longitude is meaningless at the poles
    assert np.abs(geodetic_to_ecef(lat2, lon2, alt2) - p).max() < ROUND_TRIP_TOL_M
    assert np.abs(alt2 - alt).max() < ROUND_TRIP_TOL_M
    assert np.abs(lat2 - lat).max() < 1e-9  # deg, ~0.1 mm


def test_ecef_to_geodetic_rejects_the_earth_centre():
    with pytest.raises(ValueError, match='43 km'):
        ecef_to_geodetic([1000.0, 0.0, 0.0])


@pytest.mark.parametrize('origin', ORIGINS, ids=lambda o: f'lat{o[0]:g}_lon{o[1]:g}')
def test_enu_round_trip_across_a_2km_map(origin):
    frame = LocalFrame(*origin)
    p_enu = _map_points()
    lat, lon, alt = frame.enu_to_geodetic(p_enu)
    assert lat.shape == lon.shape == alt.shape == (len(p_enu),)
    assert np.all(np.abs(lon) <= 180.0)
    back = frame.geodetic_to_enu(lat, lon, alt)
    assert back.shape == p_enu.shape
    assert np.abs(back - p_enu).max() < ROUND_TRIP_TOL_M
    # and the other way round: geodetic -> ENU -> geodetic
    again = frame.enu_to_geodetic(frame.geodetic_to_enu(lat, lon, alt))
    np.testing.assert_allclose(again[0], lat, rtol=0, atol=1e-11)
    np.testing.assert_allclose(again[2], alt, rtol=0, atol=ROUND_TRIP_TOL_M)


def test_origin_is_the_frame_origin():
    frame = LocalFrame(47.0, 8.5, 412.0)
    lat, lon, alt = frame.enu_to_geodetic([0.0, 0.0, 0.0])
    assert (float(lat), float(lon), float(alt)) == pytest.approx((47.0, 8.5, 412.0), abs=1e-9)
    np.testing.assert_allclose(frame.geodetic_to_enu(47.0, 8.5, 412.0), [0.0, 0.0, 0.0],
                               atol=1e-8)
    # straight up along the normal: same latitude and longitude, 1000 m higher
    lat, lon, alt = frame.enu_to_geodetic([0.0, 0.0, 1000.0])
    assert (float(lat), float(lon), float(alt)) == pytest.approx((47.0, 8.5, 1412.0), abs=1e-9)


def _latitude_north_of_origin(lat0_deg: float, north_m: float) -> tuple[float, float]:
    """Latitude [deg] and height [m] of ENU (0, north_m, 0), from the meridian's curvature.

    Independent of the ECEF formulas: near the origin the meridian is the circle of radius M
    tangent at the origin (M evaluated at the mid latitude, which makes the arc exact to second
    order), so the point's normal passes through that circle's centre.
    """
    lat = lat0_deg
    for _ in range(5):
        radius = float(meridian_radius_m(0.5 * (lat0_deg + lat)))
        lat = lat0_deg + math.degrees(math.atan2(north_m, radius))
    return lat, math.hypot(north_m, radius) - radius


@pytest.mark.parametrize('lat0_deg', [0.0, DEFAULT_LAT0_DEG, 60.0, 78.2232, -45.0])
def test_point_1000m_north_has_the_meridian_latitude(lat0_deg):
    frame = LocalFrame(lat0_deg, -122.0)
    lat, lon, alt = frame.enu_to_geodetic([0.0, 1000.0, 0.0])
    expected_lat, expected_alt = _latitude_north_of_origin(lat0_deg, 1000.0)
    error_m = math.radians(float(lat) - expected_lat) * float(meridian_radius_m(lat0_deg))
    assert abs(error_m) < 1e-3
    assert float(alt) == pytest.approx(expected_alt, abs=1e-3)  # the tangent plane rises ~8 cm
    assert float(lon) == pytest.approx(-122.0, abs=1e-12)
    # the tolerance tells the radii apart: the prime vertical radius N in place of M is 0.28 m
    # (78 deg) to 6.7 m (equator) off
    wrong = lat0_deg + math.degrees(math.atan2(1000.0, float(prime_vertical_radius_m(lat0_deg))))
    assert abs(math.radians(wrong - expected_lat) * float(meridian_radius_m(lat0_deg))) > 0.01


@pytest.mark.parametrize('lat0_deg', [DEFAULT_LAT0_DEG, 78.2232, -33.8568])
def test_point_1000m_east_has_the_parallel_longitude(lat0_deg):
    # the east axis is tangent to the parallel circle of radius N cos(lat0) about the Earth's axis
    frame = LocalFrame(lat0_deg, 10.0)
    _, lon, _ = frame.enu_to_geodetic([1000.0, 0.0, 0.0])
    radius = float(prime_vertical_radius_m(lat0_deg)) * math.cos(math.radians(lat0_deg))
    expected = 10.0 + math.degrees(math.atan2(1000.0, radius))
    assert float(lon) == pytest.approx(expected, abs=1e-11)


def test_vectors_rotate_between_enu_and_ecef():
    frame = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)
    lat, lon = math.radians(DEFAULT_LAT0_DEG), math.radians(DEFAULT_LON0_DEG)
    up_ecef = [math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)]
    np.testing.assert_allclose(frame.enu_vector_to_ecef([0.0, 0.0, 1.0]), up_ecef, atol=1e-15)
    np.testing.assert_allclose(frame.enu_vector_to_ecef([1.0, 0.0, 0.0]),
                               [-math.sin(lon), math.cos(lon), 0.0], atol=1e-15)
    v = np.random.default_rng(1).normal(size=(50, 3))
    np.testing.assert_allclose(frame.ecef_vector_to_enu(frame.enu_vector_to_ecef(v)), v,
                               atol=1e-14)
    np.testing.assert_allclose(frame.R_EN_ECEF @ frame.R_EN_ECEF.T, np.eye(3), atol=1e-15)


def test_geodetic_to_enu_broadcasts():
    frame = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)
    lats = DEFAULT_LAT0_DEG + np.array([0.0, 0.001, 0.002])
    out = frame.geodetic_to_enu(lats, DEFAULT_LON0_DEG, 0.0)
    assert out.shape == (3, 3)
    assert out[1, 1] == pytest.approx(111.0, abs=1.0)  # ~111 m per millidegree of latitude
    assert frame.geodetic_to_enu(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG).shape == (3,)


@pytest.mark.parametrize(('args', 'field'), [
    ((91.0, 0.0), 'lat0_deg'),
    ((-90.5, 0.0), 'lat0_deg'),
    ((float('nan'), 0.0), 'lat0_deg'),
    ((0.0, 180.5), 'lon0_deg'),
    ((0.0, '12'), 'lon0_deg'),
    ((0.0, 0.0, float('inf')), 'alt0_m'),
    ((True, 0.0), 'lat0_deg'),
])
def test_local_frame_rejects_bad_origins(args, field):
    with pytest.raises(ValueError, match=f'LocalFrame.{field}'):
        LocalFrame(*args)


def test_local_frame_is_immutable_and_comparable():
    frame = LocalFrame(1.0, 2.0)
    with pytest.raises(AttributeError):
        frame.lat0_deg = 3.0
    with pytest.raises(ValueError):
        frame.R_EN_ECEF[0, 0] = 5.0
    assert frame == LocalFrame(1.0, 2.0, 0.0)
    assert frame != LocalFrame(1.0, 2.0, 1.0)
    assert len({frame, LocalFrame(1.0, 2.0)}) == 1
