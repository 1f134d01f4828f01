"""Acceptance criteria for the buildup's physical fidelity, over the deposit rules in fidelity.RULES.

"<default>" is BuildupSettings() left as it is; "package_sphere" is the paper's literal rule. Shelter
and volume accounting must hold for every rule; slope stability, flat-ground depth and the sphere caps
are held for the default rule only (the paper's rule is reported, not held to them). The scenes and
measurements are in tests/fidelity.py; each scene runs once per parameter, and a rule that resolves to
the same deposit_domain as another (today "<default>" is "package_sphere") reuses its runs.
"""

import pytest

import snowbuild
import fidelity
from fidelity import DEFAULT, RULES

_runs = {}


def measured(scene, *args, rule):
    """fidelity.<scene>(*args, rule), run once per (scene, args, resolved rule)."""
    key = (scene.__name__, args, fidelity.resolve_rule(rule))
    if key not in _runs:
        _runs[key] = scene(*args, rule)
    return dict(_runs[key], rule_name=rule)


def held(rule):
    """Whether the stability, depth and cap criteria apply to this rule (the default only)."""
    return rule == DEFAULT


def check_volume(r):
    print(f"{r['rule']} {r['scene']}: grown {r['volume_grown']:.6f} m3, added {r['volume_added']:.6f} m3, "
          f"error {100 * r['volume_error']:+.2f}%; moves across a solid {r['crossings']}, blocked {r['blocked']}")
    assert abs(r["volume_error"]) <= 0.01
    # The free-path invariant: no package move crossed an object (audited against phi_S). For the
    # paper's rule it is reported: its remainders hop a domain radius, walked along the surface now.
    if held(r["rule_name"]):
        assert r["crossings"] == 0


# ---- shelter: every rule ---------------------------------------------------------------------------

@pytest.fixture(scope="module", params=[(t, rule) for rule in RULES for t in (0.1, 0.3)],
                ids=lambda p: f"wall{p[0]:g}-{p[1]}")
def tunnel_run(request):
    thickness, rule = request.param
    return measured(fidelity.tunnel, thickness, rule=rule)


@pytest.fixture(scope="module", params=RULES)
def slab_run(request):
    return measured(fidelity.slab_on_legs, rule=request.param)


# The default rule is held to the 1%; the paper's literal rule, whose remainders hop a domain
# radius from every one of its ~30 deposits per package, to 5% (measured 2.8-3.4%; 36% before every move
# of a package was checked to stay in free space).
SHELTER = {DEFAULT: 0.01, "package_sphere": 0.05}


def test_tunnel_floor_is_sheltered(tunnel_run):
    r = tunnel_run
    print(f"{r['rule']} {r['scene']}: inside {r['depth_inside']:.4f} m (max {r['depth_inside_max']:.4f}), "
          f"open {r['depth_open']:.4f} m, ratio {100 * r['fraction']:.2f}% ({r['seconds']:.0f} s)")
    assert r["depth_open"] > 0.5 * r["expected_open"]  # the measurement itself saw the snow
    assert r["fraction"] <= SHELTER[r["rule_name"]]


def test_ground_under_slab_is_sheltered(slab_run):
    r = slab_run
    print(f"{r['rule']} {r['scene']}: under {r['depth_inside']:.4f} m (max {r['depth_inside_max']:.4f}), "
          f"open {r['depth_open']:.4f} m, ratio {100 * r['fraction']:.2f}% ({r['seconds']:.0f} s)")
    assert r["depth_open"] > 0.5 * r["expected_open"]
    assert r["fraction"] <= SHELTER[r["rule_name"]]


def test_tunnel_volume_accounting(tunnel_run):
    check_volume(tunnel_run)


def test_slab_volume_accounting(slab_run):
    check_volume(slab_run)


# ---- slope stability on a tilted plate: held for the default rule ----------------------------------

def _plate_params():
    for rule in RULES:
        for temperature in (-5.0, -15.0):
            for slope in fidelity.plate_slopes(temperature):
                yield temperature, slope, rule


@pytest.fixture(scope="module", params=list(_plate_params()), ids=lambda p: f"{p[0]:g}C-{p[1]:g}deg-{p[2]}")
def plate_run(request):
    temperature, slope, rule = request.param
    return rule, measured(fidelity.plate, slope, temperature, rule=rule)


def test_plate_holds_snow_below_and_sheds_it_above_the_limit(plate_run):
    rule, r = plate_run
    print(f"{r['rule']} {r['scene']} (limit {r['limit']:.2f}): kept {100 * r['kept_emitted']:.1f}% of what fell, "
          f"on the face {100 * r['kept_face']:.1f}% (V/fall {100 * r['kept']:.1f}%, top face {100 * r['kept_top']:.1f}%); "
          f"emitted {r['volume_emitted']:.5f}, added {r['volume_added']:.5f}, lost {r['volume_lost']:.5f} m3 "
          f"({r['seconds']:.1f} s)")
    print(f"  the angle of repose lets {100 * r['stable_max']:.1f}% stay where it fell (edge ramps at the limit)")
    if not held(rule):
        return  # the paper's rule (package_sphere) is reported, not held to the criterion
    # Below the limit: the share of the snow that fell (on the plate and on its snow) that stays, held to
    # the 85% where the angle of repose allows that much, and else to what it allows. A stable
    # layer must taper to the plate at its edges no steeper than the limit, so snow landing on those
    # ramps slides off (plate_stable_maximum): 10 deg inside the limit the low edge's ramp runs 5.7
    # layer depths up the plate; at -15 C the 47.3 deg plate's 8 cm layer can keep at most 71.4% of
    # 12 cm of snowfall, and a plate twice as large 85.0%. Measured (-5 C / -15 C): level 100.6% / 97.9%,
    # 20 deg 100.8% / 95.3%, 35 deg 100.2% / 89.5%, 10 deg inside the limit 90.7% / 75.1%, against
    # stable maxima of 93.3 / 84.8, 92.9 / 83.7, 92.3 / 80.7 and 85.9 / 71.4% (the excess: remainders
    # sent inwards from the edges, and rounded edges a little steeper than the limit). The paper's rule
    # keeps 10-53%. The stepwise floors, below what is measured, keep any of it from slipping back.
    floor = 0.95 if r["slope"] == 0.0 else 0.85 if r["slope"] <= r["limit"] - 20.0 else 0.72
    if r["slope"] <= r["limit"] - 10.0 + 1e-9:
        assert r["kept_emitted"] >= min(0.85, r["stable_max"])
        assert r["kept_emitted"] >= floor
    elif r["slope"] >= r["limit"] + 5.0 - 1e-9:
        assert r["kept_face"] <= 0.02


@pytest.mark.parametrize("temperature", [-5.0, -15.0])
def test_a_plate_large_enough_keeps_85_percent_10_degrees_inside_the_limit(temperature):
    # The 85% on a plate where the angle of repose allows it: at twice the size (1.6 x 2.4 m) the
    # edge ramps' share halves, and the stable maximum 10 deg inside the limit is 92.7% / 85.1%
    # (-5 / -15 C). Measured: 98.9% / 92.5%.
    limit = 90.0 - snowbuild.angle_of_repose(temperature)
    r = measured(fidelity.large_plate, round(limit - 10.0, 2), temperature, rule=DEFAULT)
    print(f"{r['scene']} (limit {r['limit']:.2f}): kept {100 * r['kept_emitted']:.1f}% of what fell, the angle "
          f"of repose lets {100 * r['stable_max']:.1f}% stay ({r['seconds']:.0f} s)")
    assert r["stable_max"] >= 0.85
    assert r["kept_emitted"] >= 0.85
    check_volume(r)


def test_plate_volume_accounting(plate_run):
    check_volume(plate_run[1])


# ---- flat ground and sphere caps: held for the default rule ----------------------------------------

@pytest.fixture(scope="module", params=RULES)
def flat_run(request):
    return request.param, measured(fidelity.flat_ground, rule=request.param)


@pytest.fixture(scope="module", params=[(t, rule) for rule in RULES for t in (-2.0, -8.0)],
                ids=lambda p: f"{p[0]:g}C-{p[1]}")
def sphere_run(request):
    temperature, rule = request.param
    return rule, measured(fidelity.sphere_cap, temperature, rule=rule)


def test_flat_ground_depth_matches_snowfall(flat_run):
    rule, r = flat_run
    print(f"{r['rule']} flat ground: {r['depth']:.4f} m vs {r['expected']:.4f} m ({100 * r['ratio']:.1f}%), "
          f"CoV {r['depth_cov']:.3f} ({r['seconds']:.0f} s)")
    if held(rule):
        assert r["ratio"] == pytest.approx(1.0, abs=0.05)


def test_sphere_cap_edge_at_the_angle_of_repose(sphere_run):
    rule, r = sphere_run
    print(f"{r['rule']} {r['scene']}: cap edge {r['edge']:.0f} deg (last >= 1 voxel {r['edge_1vx']:.0f}, "
          f"first < 1 voxel {r['first_below_1vx']:.0f}), limit {r['limit']:.2f} ({r['seconds']:.0f} s)")
    print(f"  a stable layer >= 1 voxel thick can reach at most {r['edge_1vx_bound']:.1f} deg")
    if held(rule):
        # Thin snow (a tenth of a voxel) ends within 3 deg of the limit (measured +1.2 / +0.6 deg). The
        # layer at least one voxel thick within 3 deg of where a stable layer that thick can end: the
        # snow's surface may tilt no more than the limit, so on the sphere it must thin to nothing over
        # the last sqrt(2 dx / R) radians (10.1 deg at dx = R / 64; cap_edge_bound). Measured 75 / 58 deg
        # against bounds of 73.7 / 55.3 (the paper's rule: 64 / 44).
        assert r["limit"] - 3.0 <= r["edge"] <= r["limit"] + 3.0
        assert r["edge_1vx_bound"] - 3.0 <= r["edge_1vx"] <= r["limit"] + 3.0


def test_flat_ground_volume_accounting(flat_run):
    check_volume(flat_run[1])


def test_sphere_volume_accounting(sphere_run):
    check_volume(sphere_run[1])


def test_rules_are_known():
    """Each named rule is one the engine accepts (a rename would otherwise fail every scene at once)."""
    for rule in RULES:
        if rule != DEFAULT:
            snowbuild.BuildupSettings().deposit_domain = rule
