"""Snow buildup (paper section 4): the model's formulas and its behaviour on scenes with known answers."""

import numpy as np
import pytest

import snowbuild
from snowbuild.analysis import snow_depth_map, unstable_snow_fraction
from conftest import box, uv_sphere


# ---- the formulas ----------------------------------------------------------------------------------

@pytest.mark.parametrize("t, expected", [(0, 0.0), (-2, 6.151), (-5, 15.378), (-8, 24.604), (-8.5, 26.142),
                                         (-20, 34.491), (-35, 37.072)])
def test_angle_of_repose_check_values(t, expected):
    assert snowbuild.angle_of_repose(t) == pytest.approx(expected, abs=1e-3)


def test_angle_of_repose_continuous_at_branch():
    assert snowbuild.angle_of_repose(-8.5 - 1e-9) == pytest.approx(snowbuild.angle_of_repose(-8.5), abs=1e-4)


@pytest.mark.parametrize("t", [0.1, -35.1, float("nan"), 20])
def test_angle_of_repose_range(t):
    with pytest.raises(ValueError, match=r"outside the model's range \[-35, 0\] degC"):
        snowbuild.angle_of_repose(t)


def test_shape_volume():
    # The integral of the profile and the joins of its parts are tested in C++ (ShapeFunction.*).
    assert snowbuild.shape_volume(1, 1, 0.8) == pytest.approx(np.pi * 0.290667, rel=1e-5)
    assert snowbuild.shape_volume(1, 1, 1e-9) == pytest.approx(np.pi / 3, rel=1e-6)  # the cone
    assert snowbuild.shape_volume(0.1, 0.07, 0.8) == pytest.approx(0.07 * 0.01 * np.pi * 0.290667, rel=1e-5)


def test_shape_height_clamps():
    assert snowbuild.shape_height(0.1, 90.0, 15.378) == pytest.approx(0.1)  # tan(74.6 deg) > 1: clamped to r
    assert snowbuild.shape_height(0.1, 50.0, 30.0) == pytest.approx(0.1 * np.tan(np.radians(20)))
    assert snowbuild.shape_height(0.1, 20.0, 30.0) == 0.0  # unstable: nothing


# ---- scenes ----------------------------------------------------------------------------------------

def make_sim(meshes, voxel, **settings):
    s = snowbuild.BuildupSettings()
    for key, value in settings.items():
        setattr(s, key, value)
    solid = snowbuild.scan_convert(meshes, voxel, half_width=snowbuild.required_half_width(s.radius, voxel))
    return snowbuild.Simulation(solid, s)


def ground_slab(half=1.0, top=0.0, name="ground"):
    v, q = box((-half, -half, top - 0.2), (half, half, top))
    return snowbuild.Mesh(name, v, quads=q)


@pytest.fixture(scope="module")
def flat_run():
    sim = make_sim([ground_slab(1.25)], 0.02, radius=0.05, snowfall=0.03, temperature=-5.0, seed=3)
    volumes = [sim.surface.volume()]
    stats = []
    for _ in range(6):
        stats.append(sim.run_frame())
        volumes.append(sim.surface.volume())
    return sim, stats, np.diff(volumes)


def test_flat_ground_depth_is_uniform_and_matches_snowfall(flat_run):
    sim, stats, _ = flat_run
    xs = np.linspace(-0.6, 0.6, 49)
    depth = snow_depth_map(sim.surface, sim.solid, xs, xs, (-0.1, 0.5), 0.002)
    # The emitter drops snowfall x frames over the footprint of the objects and their snow; each
    # package stays where it lands (the default deposit rule), so away from the edges that is the depth.
    expected = 0.03 * len(stats)
    cv = depth.std() / depth.mean()
    print(f"flat ground: mean depth {depth.mean():.4f} m, expected {expected:.4f} m, CoV {cv:.3f}")
    assert depth.mean() == pytest.approx(expected, rel=0.05)
    # Rougher than the paper's rule (measured 0.18 against 0.07): a package of 0.52 L stays within 2-4 r
    # of where it lands instead of being spread over a ~10 r random walk.
    assert cv < 0.25


def test_snow_layer_holds_the_snow_and_drops_the_bare_band(flat_run):
    sim, _, _ = flat_run
    layer = snowbuild.DualLevelSet(sim.solid, sim.surface).snow_layer()
    # Where the layer lies on the ground, phi_D - phi_S only touches zero: a smeared-Heaviside volume
    # counts up to half a voxel of the ground's top (2.5 m x 2.5 m) as snow.
    snow = sim.surface.volume() - sim.solid.volume()
    excess = layer.volume() - snow
    # (The two measures differ by a few tenths of a percent on bumpy snow: -0.7% measured.)
    assert -0.01 * snow <= excess <= 0.5 * sim.surface.voxel_size * 2.5**2
    # The slab's underside and sides carry no snow: their band is not part of the layer.
    assert layer.active_voxel_count < 0.8 * sim.surface.active_voxel_count


def test_flat_ground_measured_volume_tracks_emitted_minus_lost(flat_run):
    _, stats, changes = flat_run
    for s, change in zip(stats, changes):
        kept = s["volume_emitted"] - s["volume_lost"] - s["volume_discarded"]
        # The deposits' own (smeared-Heaviside) measure adds up the packages that stayed...
        assert s["volume_deposited"] == pytest.approx(kept, rel=1e-3)
        # ... and volume_added is phi_D's growth by OpenVDB's measure, exactly; the two measures differ
        # on the first thin, lumpy layer (measured +6.4% in frame 1, then within 0.3%).
        assert change == pytest.approx(s["volume_added"], rel=1e-6)
        assert s["volume_added"] == pytest.approx(s["volume_deposited"], rel=0.08)
        assert s["volume_discarded"] < 0.02 * s["volume_emitted"]


def test_flat_ground_statistics_add_up(flat_run):
    _, stats, _ = flat_run
    for s in stats:
        assert s["emitted"] > 50 and s["deposits"] >= s["emitted"] - s["lost"]
        assert s["remainders"] <= s["deposits"]
        assert s["time_total"] >= s["time_trace"] + s["time_deposit"]


def test_flat_ground_stays_stable(flat_run):
    sim, _, _ = flat_run
    fraction, area = unstable_snow_fraction(sim.surface, sim.solid, -5.0)
    print(f"flat ground: unstable fraction {fraction:.4f} of {area:.2f} m2")
    assert area > 5.0 and fraction < 0.02


@pytest.fixture(scope="module", params=[-2.0, -8.0])
def sphere_run(request):
    v, t, q = uv_sphere(radius=1.0, rings=64, segments=128)
    sim = make_sim([snowbuild.Mesh("sphere", v, t, q)], 2.0 / 128, radius=0.05, snowfall=0.02,
                   temperature=request.param, seed=1)
    for _ in range(8):
        sim.run_frame()
    return request.param, sim


def cap_depth(sim, polar_deg):
    """Mean snow depth along the outward normal at a polar angle, over 36 azimuths."""
    ph, az = np.radians(polar_deg), np.linspace(0, 2 * np.pi, 36, endpoint=False)
    dirs = np.c_[np.sin(ph) * np.cos(az), np.sin(ph) * np.sin(az), np.full(36, np.cos(ph))]
    radii = np.linspace(1.0, 1.4, 801)
    phi = sim.surface.sample((dirs[:, None, :] * radii[None, :, None]).reshape(-1, 3)).reshape(36, -1)
    return float(np.mean(radii[np.argmax(phi > 0, axis=1)] - 1.0))


def test_sphere_cap_stops_near_the_angle_of_repose(sphere_run):
    temperature, sim = sphere_run
    limit = 90.0 - snowbuild.angle_of_repose(temperature)  # 83.85 at -2 degC, 65.40 at -8 degC
    dx = sim.surface.voxel_size
    depths = {p: cap_depth(sim, p) for p in np.arange(0.0, 100.0, 1.0)}
    edge = max(p for p, d in depths.items() if d > 0.1 * dx)
    print(f"sphere at {temperature} degC: cap edge {edge:.0f} deg, model limit {limit:.2f} deg")
    assert edge <= limit + 3.0
    assert edge >= limit - 8.0
    # Remainders hop downhill, so the pole itself thins; the cap as a whole carries the snow.
    assert np.mean([depths[p] for p in np.arange(0.0, 31.0, 1.0)]) > dx


def test_sphere_cap_stable(sphere_run):
    temperature, sim = sphere_run
    fraction, area = unstable_snow_fraction(sim.surface, sim.solid, temperature)
    print(f"sphere at {temperature} degC: unstable fraction {fraction:.4f} of {area:.2f} m2")
    assert fraction < 0.05


def test_warm_cap_is_wider():
    v, t, q = uv_sphere(radius=1.0, rings=64, segments=128)
    mesh = snowbuild.Mesh("sphere", v, t, q)
    edges = {}
    for temperature in (-2.0, -8.0):
        sim = make_sim([mesh], 2.0 / 64, radius=0.08, snowfall=0.04, temperature=temperature, seed=2)
        for _ in range(4):
            sim.run_frame()
        dx = sim.surface.voxel_size
        edges[temperature] = max(p for p in range(0, 100) if cap_depth(sim, p) > 0.25 * dx)
    assert edges[-2.0] > edges[-8.0] + 10


def test_sheltered_ground_under_a_slab_gets_almost_no_snow():
    legs = [box((x - 0.05, y - 0.05, 0.0), (x + 0.05, y + 0.05, 0.5)) for x in (-0.6, 0.6) for y in (-0.6, 0.6)]
    meshes = [ground_slab(1.4)] + [snowbuild.Mesh(f"leg{i}", v, quads=q) for i, (v, q) in enumerate(legs)]
    v, q = box((-0.75, -0.75, 0.5), (0.75, 0.75, 0.6))
    meshes.append(snowbuild.Mesh("slab", v, quads=q))
    sim = make_sim(meshes, 0.025, radius=0.03, snowfall=0.02, temperature=-5.0, seed=4)
    grown_from = sim.surface.volume() - sim.solid.volume()
    added = sum(sim.run_frame()["volume_added"] for _ in range(5))
    # Thin snow on thin objects is where re-initialization loses volume (first-order upwinding lost 12%
    # here, HJWENO5 3%).
    grown = sim.surface.volume() - sim.solid.volume() - grown_from
    assert grown == pytest.approx(added, rel=0.05)
    xs = np.linspace(-0.35, 0.35, 15)
    on_slab = snow_depth_map(sim.surface, sim.solid, xs, xs, (0.3, 1.2), 0.004)
    # Snow blown or hopping in from the edges reaches about 10 r under it: look beneath the middle.
    under = [cap_depth_below(sim, x, y) for x in xs for y in xs]
    open_ground = snow_depth_map(sim.surface, sim.solid, np.linspace(0.95, 1.1, 5), np.linspace(-0.3, 0.3, 5),
                                 (-0.1, 0.5), 0.004)
    print(f"slab: on top {on_slab.mean():.4f} m, beneath {np.mean(under):.4f} m, open ground {open_ground.mean():.4f} m")
    assert on_slab.mean() > 0.05
    assert np.mean(under) < 0.1 * open_ground.mean()


def cap_depth_below(sim, x, y):
    """Snow depth on the ground (top at z=0) at (x, y): first crossing going up from inside the ground."""
    zs = np.linspace(-0.05, 0.45, 501)
    phi = sim.surface.sample(np.c_[np.full_like(zs, x), np.full_like(zs, y), zs])
    return float(zs[np.argmax(phi > 0)])


def test_same_seed_same_snow_on_one_and_two_threads():
    results = []
    for threads in (1, 2):
        snowbuild.set_thread_count(threads)
        try:
            sim = make_sim([ground_slab(0.5)], 0.025, radius=0.05, snowfall=0.03, seed=9, buffer_size=16)
            for _ in range(3):
                sim.run_frame()
        finally:
            snowbuild.set_thread_count(0)
        results.append(sim.surface)
    pts = np.random.default_rng(0).uniform([-0.6, -0.6, -0.1], [0.6, 0.6, 0.3], size=(20000, 3))
    assert results[0].active_voxel_count == results[1].active_voxel_count
    assert np.array_equal(results[0].sample(pts), results[1].sample(pts))


def test_deposits_planned_side_by_side_give_the_snow_of_one_by_one():
    # On a sphere, layers and wider domains read past the region a deposit is expected to use, so some
    # plans made beside earlier ones read what those wrote and are made again. One thread plans one
    # deposit at a time; two and four plan up to 4 and 8 side by side.
    v, t, q = uv_sphere(radius=1.0, rings=64, segments=128)
    surfaces, replanned = [], []
    for threads in (1, 2, 4):
        snowbuild.set_thread_count(threads)
        try:
            sim = make_sim([snowbuild.Mesh("sphere", v, t, q)], 2.0 / 128, radius=0.05, snowfall=0.02, seed=1)
            replanned.append(sum(sim.run_frame()["replanned"] for _ in range(6)))
        finally:
            snowbuild.set_thread_count(0)
        surfaces.append(sim.surface)
    print("replanned on 1 / 2 / 4 threads:", replanned)
    assert replanned[0] == 0 and replanned[2] > 0
    pts = np.random.default_rng(2).uniform([-1.2, -1.2, -1.2], [1.2, 1.2, 1.3], size=(20000, 3))
    for other in surfaces[1:]:
        assert other.active_voxel_count == surfaces[0].active_voxel_count
        assert np.array_equal(other.sample(pts), surfaces[0].sample(pts))


def test_save_and_restore_continues_exactly(tmp_path):
    def fresh():
        return make_sim([ground_slab(0.5)], 0.025, radius=0.05, snowfall=0.03, seed=5)

    straight = fresh()
    for _ in range(3):
        straight.run_frame()
    first = fresh()
    first.run_frame()
    path = str(tmp_path / "state.vdb")
    snowbuild.write_vdb(path, [first.surface, first.solid], {"frame": first.frame, "carry": first.emission_carry})
    grids, meta = snowbuild.read_vdb(path)
    resumed = snowbuild.Simulation.restore(grids["solid"], grids["surface"], first.settings, meta["frame"],
                                           meta["carry"])
    for _ in range(2):
        resumed.run_frame()
    assert resumed.frame == straight.frame == 3
    pts = np.random.default_rng(1).uniform([-0.6, -0.6, -0.1], [0.6, 0.6, 0.3], size=(20000, 3))
    assert np.array_equal(resumed.surface.sample(pts), straight.surface.sample(pts))
    assert resumed.surface.active_voxel_count == straight.surface.active_voxel_count


def test_cancel_keeps_the_last_complete_frame():
    sim = make_sim([ground_slab(0.5)], 0.025, radius=0.05, snowfall=0.03, seed=5)
    sim.run_frame()
    before = sim.surface
    interrupter = snowbuild.Interrupter()
    interrupter.cancel()
    with pytest.raises(snowbuild.Cancelled):
        sim.run_frame(interrupter)
    assert sim.frame == 1 and sim.surface is before


def test_band_too_narrow_for_radius_is_refused():
    solid = snowbuild.scan_convert([ground_slab(0.5)], 0.02, half_width=3)
    s = snowbuild.BuildupSettings()
    s.radius = 0.1
    with pytest.raises(ValueError, match=r"narrow band is 3 voxels but packages of radius 0\.1.* need 7 .*half_width=7"):
        snowbuild.Simulation(solid, s)


@pytest.mark.parametrize("field, value, message", [
    ("temperature", 5.0, r"setting 'temperature' is 5 but must be on \[-35, 0\] degrees C"),
    ("radius", 0.0, r"setting 'radius' is 0 but must be on \[0\.0001, 100\] m"),
    ("alpha", 1.5, r"setting 'alpha' is 1\.5"),
    ("snowfall", -1.0, r"setting 'snowfall' is -1"),
    ("buffer_size", 0, r"setting 'buffer_size' is 0"),
])
def test_bad_settings_are_refused(field, value, message):
    solid = snowbuild.scan_convert([ground_slab(0.5)], 0.05, half_width=5)
    s = snowbuild.BuildupSettings()
    with pytest.raises(ValueError, match=message):  # an int out of range is refused as it is set
        setattr(s, field, value)
        snowbuild.Simulation(solid, s)


def test_fit_volume_domain_deposits_each_package_in_fewer_raises_and_conserves_snow():
    runs = {}
    for domain in ("package_sphere", "fit_volume"):
        sim = make_sim([ground_slab(0.75)], 0.02, radius=0.05, snowfall=0.02, seed=6, deposit_domain=domain)
        before = sim.surface.volume()
        stats = sim.run_frame()
        runs[domain] = stats
        kept = stats["volume_emitted"] - stats["volume_lost"] - stats["volume_discarded"]
        assert stats["volume_added"] == pytest.approx(kept, rel=0.05)
        assert sim.surface.volume() - before == pytest.approx(stats["volume_added"], rel=0.05)
    per_package = {d: s["deposits"] / s["emitted"] for d, s in runs.items()}
    print(f"deposits per package: {per_package}")
    assert per_package["fit_volume"] < 0.5 * per_package["package_sphere"]


def test_hold_domain_deposits_a_package_where_it_lands():
    """The default rule holds a package in one or two deposits on level ground (the paper's rule: a
    chain of ~30 raises hopping ~10 r), and conserves the snow. On this 0.75 m slab, where a package
    landing within a few r of an edge makes a second deposit further in, 1.78 a package (1.39 when that
    rest went over the edge; the frame kept 102% of its snow then against 99%)."""
    runs = {}
    for domain in ("hold", "package_sphere"):
        sim = make_sim([ground_slab(0.75)], 0.02, radius=0.05, snowfall=0.02, seed=6, deposit_domain=domain)
        before = sim.surface.volume()
        stats = sim.run_frame()
        runs[domain] = stats
        assert sim.surface.volume() - before == pytest.approx(stats["volume_added"], rel=1e-6)
        assert stats["crossings"] == 0 or domain != "hold"
    per_package = {d: s["deposits"] / s["emitted"] for d, s in runs.items()}
    kept = {d: s["volume_added"] / s["volume_emitted"] for d, s in runs.items()}
    print(f"deposits per package: {per_package}; kept {kept}")
    assert per_package["hold"] < 2.0 and per_package["package_sphere"] > 10
    assert kept["hold"] > kept["package_sphere"] + 0.05


def test_unknown_deposit_domain_is_refused():
    s = snowbuild.BuildupSettings()
    with pytest.raises(ValueError, match=r"setting 'deposit_domain' is 'cube' but must be one of 'hold', 'package_sphere', 'fit_volume'"):
        s.deposit_domain = "cube"
