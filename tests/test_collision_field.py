"""Packages wider than the narrow band: the 8-voxel band and the coarse collision field past it give the
snow a band of r/dx + 2 voxels gives (shelter, depth on open ground, the volume accounts), and the estimate
counts the field."""

import math

import pytest

import snowbuild
import fidelity

K = 10  # package radius in voxels: band r/dx + 2 = 12 against 8 with the field
DX = 0.01


def _slab(wide):
    """fidelity.slab_on_legs with 0.1 m packages on 1 cm voxels, its band narrow (the default) or wide."""
    def make_sim(meshes, voxel, rule, **settings):
        s = snowbuild.BuildupSettings()
        for key, value in dict(settings, radius=K * DX).items():
            setattr(s, key, value)
        half_width = math.ceil(s.radius / DX) + 2 if wide else snowbuild.required_half_width(s.radius, DX)
        return snowbuild.Simulation(snowbuild.scan_convert(meshes, DX, half_width=half_width), s)
    saved, fidelity.make_sim = fidelity.make_sim, make_sim
    saved_picture, fidelity.picture = fidelity.picture, lambda *a, **k: None
    try:
        return fidelity.slab_on_legs(fidelity.DEFAULT, frames=4)
    finally:
        fidelity.make_sim, fidelity.picture = saved, saved_picture


@pytest.fixture(scope="module")
def slabs():
    return {"wide": _slab(True), "narrow": _slab(False)}


def test_the_band_stops_at_eight_voxels():
    assert snowbuild.required_half_width(K * DX, DX) == 8
    assert snowbuild.required_half_width(0.06, DX) == 8
    assert snowbuild.required_half_width(0.05, DX) == 7  # r/dx + 2: no field needed
    assert snowbuild.required_half_width(0.001, DX) == 3


def test_the_collision_field_keeps_the_shelter_and_the_open_ground(slabs):
    wide, narrow = slabs["wide"], slabs["narrow"]
    for run in (wide, narrow):
        assert run["fraction"] < 0.01  # under the slab: almost nothing
        assert run["crossings"] == 0
        assert abs(run["volume_error"]) < 0.05
    # Open ground: the same depth within 8% (the two runs' packages take other ways after the first
    # contacts, which the coarse field places within a quarter voxel of the wide band's).
    assert narrow["depth_open"] == pytest.approx(wide["depth_open"], rel=0.08)
    # What each kept of what fell, within six packages (of about 150): the runs' packages take other
    # ways after the first contacts, and the patch follows the snow's footprint, so the two need not
    # even emit the same number of packages (150 and 160 once).
    package = 4.0 / 3.0 * math.pi * (K * DX) ** 3
    kept = {name: run["volume_added"] / run["volume_emitted"] for name, run in slabs.items()}
    assert abs(kept["narrow"] - kept["wide"]) <= 6 * package / wide["volume_emitted"]
    assert narrow["lost"] <= wide["lost"] + 3


def test_the_estimate_counts_the_collision_field(box_mesh):
    assert snowbuild.estimate_collision_bytes([box_mesh], DX, 0.05) == 0  # the band covers r/dx + 2
    small = snowbuild.estimate_collision_bytes([box_mesh], DX, 0.2)
    large = snowbuild.estimate_collision_bytes([box_mesh], DX, 0.4)
    assert 0 < small < large
    # A 1 m box (6 m^2) at h = 4 cm with a 0.28 m band: a few hundred thousand voxels of 32 bytes.
    assert 1e6 < small < 1e8
    with pytest.raises(ValueError, match="must be > 0"):
        snowbuild.estimate_collision_bytes([box_mesh], 0.0, 0.2)
