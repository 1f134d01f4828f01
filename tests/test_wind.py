"""The wind (paper section 4): a Stable-Fluids field around the scene, and snowflakes carried by it."""

import numpy as np
import pytest

import snowbuild
from conftest import box


def slab(lo, hi, name):
    v, q = box(lo, hi)
    return snowbuild.Mesh(name, v, quads=q)


def settings(**values):
    s = snowbuild.BuildupSettings()
    for key, value in values.items():
        setattr(s, key, value)
    return s


@pytest.fixture(scope="module")
def building_wind():
    ground = slab((-5, -5, -0.3), (5, 5, 0), "ground")
    building = slab((-1, -1, 0), (1, 1, 2), "building")
    solid = snowbuild.scan_convert([ground, building], 0.1, half_width=4)
    field = snowbuild.WindField(solid, settings(wind_speed=1.0, wind_resolution=48))
    return field, field.solve()


def test_divergence_free_in_fluid_cells(building_wind):
    field, stats = building_wind
    print(f"wind solve: {stats}")
    assert stats["max_divergence"] < 1e-4 and field.max_divergence() == stats["max_divergence"]


def test_no_flow_into_solid_cells(building_wind):
    field, _ = building_wind
    assert field.solid_face_flux() == 0.0


def test_flow_stagnates_windward_and_speeds_up_over_the_top(building_wind):
    field, _ = building_wind
    windward = field.velocity([[-1.15, 0.0, 1.0]])[0]
    above = field.velocity([[0.0, 0.0, 3.2]])[0]
    side = field.velocity([[0.0, 1.6, 1.0]])[0]
    upstream = field.velocity([[-4.0, 0.0, 1.0]])[0]
    print(f"windward {windward}, above {above}, beside {side}, upstream {upstream}")
    assert np.linalg.norm(windward) < 0.35
    assert above[0] > 1.02 and side[0] > 1.02
    assert upstream[0] == pytest.approx(1.0, abs=0.2)


def test_uniform_wind_stays_uniform_without_obstacles():
    ground = slab((-3, -3, -0.4), (3, 3, -0.3), "far_below")  # a scene the domain is built around
    solid = snowbuild.scan_convert([ground], 0.1, half_width=4)
    s = settings(wind_speed=2.0, wind_direction=30.0, wind_resolution=24)
    field = snowbuild.WindField(solid, s)
    field.solve()
    pts = np.random.default_rng(0).uniform([-3, -3, 0.5], [3, 3, 2.0], size=(200, 3))
    expected = 2.0 * np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0])
    assert np.abs(field.velocity(pts) - expected).max() < 1e-3


def test_package_in_uniform_wind_lands_displaced_by_the_drift():
    # A thin floor that holds no wind-cell centre leaves the wind uniform: the case the formula is for.
    dx, r, vt, u, start_z = 0.05, 0.05, 1.0, 1.5, 3.0
    floor = slab((-10, -3, -0.02), (10, 3, 0.0), "floor")
    solid = snowbuild.scan_convert([floor], dx, half_width=snowbuild.required_half_width(r, dx))
    s = settings(radius=r, terminal_speed=vt, wind_speed=u, wind_resolution=32)
    assert snowbuild.WindField(solid, s).solve()["solid_cells"] == 0
    for speed in (0.0, u):
        s.wind_speed = speed
        x, y, z = snowbuild.Simulation(solid, s).landing_point((0.0, 0.0, start_z), r)
        drift = speed * (start_z - z) / vt
        print(f"wind {speed} m/s: landed at x = {x:.3f} m, expected {drift:.3f} m")
        assert x == pytest.approx(drift, abs=dx) and abs(y) < 1e-6 and z == pytest.approx(r, abs=0.25 * dx)
