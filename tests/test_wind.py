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
    field = snowbuild.WindField(solid, settings(wind_speed=1.0, wind_resolution=64))
    return field, field.solve()


def test_divergence_free_in_fluid_cells(building_wind):
    field, stats = building_wind
    print(f"wind solve: {stats}")
    assert stats["max_divergence"] < 1e-4 and field.max_divergence() == stats["max_divergence"]


def test_multigrid_preconditioned_projections_take_few_iterations(building_wind):
    _, stats = building_wind
    # One projection per advection step, plus the first and the final exact one; Jacobi-preconditioned
    # CG took ~75-110 iterations each.
    projections = stats["iterations"] + 2
    assert stats["pressure_iterations"] <= 15 * projections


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


# ---- solids thinner than a wind cell ------------------------------------------------------------------

THIN_DX = 0.02  # level-set voxel; the wind cells below are 0.153 m, so a 2-voxel solid is 1/4 of a cell


def test_a_wall_thinner_than_a_wind_cell_shelters_its_lee():
    # A wall 2 voxels (0.04 m) thick across the wind, on a thick ground. No wind-cell centre lies inside
    # it, so classifying cells by their centre alone (before faces were closed) left the wind uniform:
    # 1.00 m/s in the lee, 1.03 upwind, 1.00 beside (measured at b8a015f).
    meshes = [slab((-2, -2, -0.5), (2, 2, 0), "ground"), slab((0, -1, 0), (2 * THIN_DX, 1, 1.0), "wall")]
    solid = snowbuild.scan_convert(meshes, THIN_DX, half_width=3)
    field = snowbuild.WindField(solid, settings(wind_speed=1.0, wind_resolution=40))
    h, origin = field.cell_size, field.origin
    centres = origin[0] + (np.arange(field.dims[0]) + 0.5) * h
    assert h > 3 * 2 * THIN_DX and not np.any((centres >= 0) & (centres <= 2 * THIN_DX))
    stats = field.solve()
    assert stats["thin_faces"] > 0  # no air through them: WindField.NoAirPassesAClosedFace (C++)
    speed = lambda p: float(np.linalg.norm(field.velocity([p])[0]))  # noqa: E731
    lee, upwind, side = speed((0.3, 0.0, 0.4)), speed((-1.5, 0.0, 0.4)), speed((0.3, 1.7, 0.4))
    print(f"thin wall (cell {h:.3f} m): {stats['thin_faces']} faces closed; speed at z = 0.4 m: lee (0.3 m "
          f"downwind) {lee:.2f}, upwind {upwind:.2f}, beside the wall's end {side:.2f} m/s")
    # Measured: lee 0.44 (a recirculating eddy), upwind 0.82, beside 1.15.
    assert lee < 0.6 * upwind and lee < 0.5 * side


def test_a_ground_thinner_than_a_wind_cell_lets_no_air_through():
    # A 3 x 3 m plane 2 voxels thick with a block on it, over empty air (a thick marker far below fixes
    # the domain, so the plane can be put on a level of horizontal wind faces: their values are the
    # flow through it). The wind dives in front of the block; with cells classified by their centre
    # alone it dived through the plane: max |w| 0.49 m/s at the plane and 0.23 one cell below it, against
    # 0.20 one cell above (measured at b8a015f).
    marker, dz = slab((-2, -2, -1.0), (2, 2, -0.6), "marker"), THIN_DX
    def field_with_plane(z):
        meshes = [marker, slab((-0.3, -0.3, z + dz), (0.3, 0.3, 0.6), "block"),
                  slab((-1.5, -1.5, z - dz), (1.5, 1.5, z + dz), "plane")]
        return snowbuild.WindField(snowbuild.scan_convert(meshes, THIN_DX, half_width=3),
                                   settings(wind_speed=1.0, wind_resolution=40))
    first = field_with_plane(0.0)
    h, origin = first.cell_size, first.origin
    levels = origin[2] + np.arange(first.dims[2] + 1) * h
    z = float(levels[np.argmin(np.abs(levels))])  # the face level nearest z = 0
    field = field_with_plane(z)
    assert field.origin == origin and field.cell_size == h  # the plane's height does not move the domain
    assert h / 2 > dz  # the nearest cell centres, z -+ h/2, lie outside the plane [z - dz, z + dz]
    stats = field.solve()
    g = np.stack(np.meshgrid(np.arange(-1.2, 1.21, 0.05), np.arange(-1.2, 1.21, 0.05), [z]), -1).reshape(-1, 3)
    g = g[(np.abs(g[:, 0]) > 0.35) | (np.abs(g[:, 1]) > 0.35)]  # off the block
    through, above, below = (float(np.abs(field.velocity(g + [0, 0, d])[:, 2]).max()) for d in (0.0, h, -h))
    print(f"thin ground (cell {h:.3f} m): {stats['thin_faces']} faces closed; max |w| through the plane "
          f"{through:.2g}, one cell above {above:.3f}, one cell below {below:.3f} m/s")
    # Measured: through 2e-10, above 0.116, below 0.013.
    assert through < 1e-6
    assert below < 0.25 * above


def test_uniform_wind_stays_uniform_without_obstacles():
    ground = slab((-3, -3, -0.4), (3, 3, -0.3), "far_below")  # a scene the domain is built around
    solid = snowbuild.scan_convert([ground], 0.1, half_width=4)
    s = settings(wind_speed=2.0, wind_direction=30.0, wind_resolution=24)
    field = snowbuild.WindField(solid, s)
    field.solve()
    pts = np.random.default_rng(0).uniform([-3, -3, 0.5], [3, 3, 2.0], size=(200, 3))
    expected = 2.0 * np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0])
    assert np.abs(field.velocity(pts) - expected).max() < 1e-3


def test_zero_wind_reproduces_still_air_exactly():
    ground = slab((-0.5, -0.5, -0.2), (0.5, 0.5, 0.0), "ground")
    solid = snowbuild.scan_convert([ground], 0.025, half_width=4)
    runs = []
    for s in (settings(radius=0.05, snowfall=0.03, seed=2),
              settings(radius=0.05, snowfall=0.03, seed=2, wind_speed=0.0, wind_direction=45.0)):
        sim = snowbuild.Simulation(solid, s)
        stats = sim.run_frame()
        assert stats["wind_solved"] is False
        runs.append(sim.surface)
    pts = np.random.default_rng(4).uniform([-0.6, -0.6, -0.1], [0.6, 0.6, 0.3], size=(10000, 3))
    assert np.array_equal(runs[0].sample(pts), runs[1].sample(pts))


def small_windy_scene():
    ground = slab((-1.0, -1.0, -0.2), (1.0, 1.0, 0.0), "ground")
    block = slab((-0.2, -0.2, 0.0), (0.2, 0.2, 0.4), "block")
    solid = snowbuild.scan_convert([ground, block], 0.04, half_width=5)
    return solid, settings(radius=0.06, snowfall=0.03, seed=8, wind_speed=1.0, wind_direction=20.0,
                           wind_resolution=20, flutter=0.1, buffer_size=32)


def test_wind_is_deterministic_across_thread_counts():
    surfaces = []
    for threads in (1, 2):
        snowbuild.set_thread_count(threads)
        try:
            solid, s = small_windy_scene()
            sim = snowbuild.Simulation(solid, s)
            stats = [sim.run_frame() for _ in range(2)]
        finally:
            snowbuild.set_thread_count(0)
        assert stats[0]["wind_solved"] is True
        surfaces.append(sim.surface)
    pts = np.random.default_rng(5).uniform([-1.1, -1.1, -0.1], [1.1, 1.1, 0.6], size=(20000, 3))
    assert np.array_equal(surfaces[0].sample(pts), surfaces[1].sample(pts))


def test_wind_resume_equals_an_uninterrupted_run(tmp_path):
    from snowbuild.bake import Bake
    solid, s = small_windy_scene()
    meshes = [slab((-1.0, -1.0, -0.2), (1.0, 1.0, 0.0), "ground"), slab((-0.2, -0.2, 0.0), (0.2, 0.2, 0.4), "block")]
    values = dict(s.to_dict(), voxel_size=0.04, frames=3)
    Bake(meshes, values, tmp_path / "straight").run(1, 3)
    Bake(meshes, values, tmp_path / "resumed").run(1, 1)
    Bake(meshes, values, tmp_path / "resumed").run(1, 3)
    assert (tmp_path / "resumed" / "snow_0001.wind.vdb").exists()
    a = snowbuild.read_vdb(str(tmp_path / "straight" / "snow_0003.vdb"))[0]["surface"]
    b = snowbuild.read_vdb(str(tmp_path / "resumed" / "snow_0003.vdb"))[0]["surface"]
    pts = np.random.default_rng(6).uniform([-1.1, -1.1, -0.1], [1.1, 1.1, 0.6], size=(20000, 3))
    assert a.active_voxel_count == b.active_voxel_count
    assert np.array_equal(a.sample(pts), b.sample(pts))


# ---- the paper's Figure 12: three buildings on a 10 x 10 m plane --------------------------------------

BUILDINGS = [((-3.5, -3.0, 0.0), (-1.5, -1.0, 2.0)), ((-0.5, 0.5, 0.0), (1.5, 3.0, 1.5)), ((2.0, -3.0, 0.0), (3.0, -1.5, 2.5))]


def figure12(wind_speed, frames=4):
    meshes = [slab((-5, -5, -0.3), (5, 5, 0), "plane")] + [slab(lo, hi, f"building{i}") for i, (lo, hi) in enumerate(BUILDINGS)]
    s = settings(radius=0.1, temperature=-3.0, snowfall=0.03, seed=12, wind_speed=wind_speed, wind_resolution=64)
    dx = 10.0 / 128
    solid = snowbuild.scan_convert(meshes, dx, half_width=snowbuild.required_half_width(0.1, dx))
    sim = snowbuild.Simulation(solid, s)
    stats = [sim.run_frame() for _ in range(frames)]
    xs = np.arange(-4.95, 5.0, 0.1)
    depth = snow_depth(sim, xs)
    return sim, stats, xs, depth


def snow_depth(sim, xs):
    from snowbuild.analysis import snow_depth_map
    return snow_depth_map(sim.surface, sim.solid, xs, xs, (-0.1, 3.5), 0.01)


def side_means(depth, xs, building, width=1.0):
    (x0, y0, _), (x1, y1, _) = building
    rows = (xs > y0) & (xs < y1)
    windward = depth[np.ix_(rows, (xs > x0 - width) & (xs < x0 - 0.1))].mean()
    leeward = depth[np.ix_(rows, (xs > x1 + 0.1) & (xs < x1 + width))].mean()
    return windward, leeward


@pytest.mark.slow
def test_figure12_wind_makes_the_snow_on_the_ground_non_uniform():
    import os
    from snowbuild.images import write_depth_png
    out = os.environ.get("SNOWBUILD_PICTURES", os.path.join(os.path.dirname(__file__), "..", "out", "pictures"))
    os.makedirs(out, exist_ok=True)
    ratios = {}
    for speed in (0.0, 1.0):
        sim, stats, xs, depth = figure12(speed)
        write_depth_png(os.path.join(out, f"figure12_wind_{speed:g}.png"), depth, vmax=0.25, scale=4)
        sides = [side_means(depth, xs, b) for b in BUILDINGS]
        ratios[speed] = [w / max(l, 1e-6) for w, l in sides]
        solved = [s["wind_solved"] for s in stats]
        print(f"Figure 12, wind {speed} m/s: windward/leeward mean depth per building "
              + ", ".join(f"{w:.3f}/{l:.3f} m = {w / max(l, 1e-6):.2f}" for w, l in sides)
              + f"; wind re-solved in frames {[i + 1 for i, x in enumerate(solved) if x]}"
              + f"; carried off steep faces {sum(s.get('entrained', 0) for s in stats)}"
              + f"; {sum(s['time_total'] for s in stats):.1f} s")
    still, windy = np.mean(ratios[0.0]), np.mean(ratios[1.0])
    print(f"Figure 12: mean windward/leeward ratio {still:.2f} in still air, {windy:.2f} in wind")
    # Still air: both sides alike. A package (r = 0.1 m) is 4.2 L and stays where it lands, so a 2 m2
    # strip holds ~57 of them; placed independently they gave +-13% of shot noise (measured 0.84 and,
    # mirrored, 0.88); jittered over the patch (even snowfall), 1.05.
    assert abs(still - 1.0) < 0.15
    # Wind: more on the windward side than in still air (the lee lies in the snow shadow of the roof,
    # which catches what the wind would have carried there). Measured 1.43 against 1.05. It was 1.82
    # against 0.84 while snow blown against a windward wall slid down it to its foot whatever the air
    # along the wall did, and before even snowfall took the still-air ratio's noise out.
    assert windy - still > 0.25
    assert all(wind > s for wind, s in zip(ratios[1.0], ratios[0.0]))


def test_wind_domain_follows_the_solid_not_the_snow():
    """The Python WindField is the one a Simulation solves: its domain is built round phi_S, and the
    snow (phi_D) only decides which cells are solid. (It used to take the box of whatever grid it was
    given, so a field made from a snowed-on surface lay elsewhere than the simulation's.)"""
    ground = slab((-0.5, -0.5, -0.2), (0.5, 0.5, 0.0), "ground")
    solid = snowbuild.scan_convert([ground], 0.05, half_width=snowbuild.required_half_width(0.05, 0.05))
    s = settings(radius=0.05, snowfall=0.2, wind_speed=1.0, wind_resolution=16)
    sim = snowbuild.Simulation(solid, s)
    sim.run_frame()
    assert sim.surface.bounds()[1][2] > solid.bounds()[1][2] + 0.1  # the snow raised the scene's top
    bare, snowed = snowbuild.WindField(solid, s), snowbuild.WindField(solid, s, surface=sim.surface)
    assert (snowed.origin, snowed.dims, snowed.cell_size) == (bare.origin, bare.dims, bare.cell_size)
    assert snowed.solve()["solid_cells"] > bare.solve()["solid_cells"]


def _post_in_wind(rule):
    """Three 5 cm posts 0.7 m high, 0.6 m apart across the wind, on a ground slab in 4 m/s wind along +X,
    4 frames of 2 cm; the snow depth at the posts' upwind feet (8 cm from their axes) and on rings 25 cm
    from them, each averaged round the upwind half-circles."""
    ys = (-0.6, 0.0, 0.6)
    meshes = [slab((-1.5, -1.0, -0.1), (1.5, 1.0, 0.0), "ground")] + [
        slab((-0.025, y - 0.025, 0.0), (0.025, y + 0.025, 0.7), f"post{i}") for i, y in enumerate(ys)]
    s = settings(radius=0.05, snowfall=0.02, temperature=-5.0, seed=5, wind_speed=4.0, wind_resolution=64)
    if rule is not None:
        s.deposit_domain = rule
    solid = snowbuild.scan_convert(meshes, 0.025, half_width=snowbuild.required_half_width(s.radius, 0.025))
    sim = snowbuild.Simulation(solid, s)
    entrained = sum(sim.run_frame().get("entrained", 0) for _ in range(4))
    a = np.radians(np.linspace(100.0, 260.0, 17))  # the upwind half, facing -X

    def depth(radius):
        zs = np.arange(-0.05, 0.6, 0.002)
        xy = np.concatenate([np.c_[radius * np.cos(a), y + radius * np.sin(a)] for y in ys])
        p = np.stack([np.repeat(xy[:, :1], len(zs), 1), np.repeat(xy[:, 1:], len(zs), 1),
                      np.broadcast_to(zs, (len(xy), len(zs)))], -1).reshape(-1, 3)
        top = lambda grid: zs[np.argmax(grid.sample(p).reshape(len(xy), -1) > 0, axis=1)]  # noqa: E731
        return float(np.mean(top(sim.surface) - top(sim.solid)))

    return depth(0.08), depth(0.25), entrained


def test_wind_carries_snow_off_a_post_instead_of_down_it():
    # Snow blown against a thin post's face slid down it (slide packages ignore the wind) and grew a
    # drift at its upwind foot from the post's whole height: a table's legs in 4 m/s wind had 28 / 25 cm
    # at 8 cm from their upwind feet against 18 / 17 cm at 25 cm. On the default rule the wind carries
    # it off a face too steep to hold it where the air along the face beats gravity (entrainedBy):
    # 15 / 17 against 19 / 15 cm. Measured here: 10.4 cm at the feet against 12.4 on the rings (28.2
    # against 18.1 before); the paper's rule, unchanged, 13.1 against 11.9. With 48 wind cells instead of
    # 64 the flow round a post is too coarse to carry much off its windward face.
    foot, ring, entrained = _post_in_wind(None)
    paper_foot, paper_ring, paper_entrained = _post_in_wind("package_sphere")
    print(f"posts in 4 m/s wind: upwind feet {100 * foot:.1f} cm, 25 cm out {100 * ring:.1f} cm, "
          f"{entrained} carried off; the paper's rule {100 * paper_foot:.1f} / {100 * paper_ring:.1f} cm, "
          f"{paper_entrained}")
    assert entrained > 0 and paper_entrained == 0
    assert foot <= ring
