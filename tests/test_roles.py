"""Per-object roles (receive / block / ignore) and face masks: where snow may stick (issue #13)."""

import numpy as np
import pytest

import snowbuild
from snowbuild import bake as sb_bake
from snowbuild import scene as sb_scene
from snowbuild.analysis import top_surface_height
from conftest import box
from fidelity import depth_up

VOXEL = 0.04
SETTINGS = dict(radius=0.05, snowfall=0.03, temperature=-5.0, seed=5)
FRAMES = 2
# A box's quads (conftest.box, scene.box_mesh): the last is its top face (+Z).
TOP = 5


def box_mesh(name, lo, hi, sticks=None):
    v, q = box(lo, hi)
    return snowbuild.Mesh(name, v, quads=q, sticks=sticks)


def run(meshes, frames=FRAMES):
    s = snowbuild.BuildupSettings()
    for key, value in SETTINGS.items():
        setattr(s, key, value)
    solid = snowbuild.scan_convert(meshes, VOXEL, half_width=snowbuild.required_half_width(s.radius, VOXEL))
    sim = snowbuild.Simulation(solid, s, no_stick=snowbuild.no_stick_mask(meshes, VOXEL))
    stats = [sim.run_frame() for _ in range(frames)]
    return sim, stats


def top_depth(sim, lo, hi, z_range):
    """Mean snow depth on the top of whatever lies in the square [lo, hi]^2 within z_range."""
    xs = np.linspace(lo, hi, 9)
    return depth_on_top(sim.surface, sim.solid, xs, xs, z_range)


def ground():
    return box_mesh("ground", (-1.5, -1.5, -0.2), (1.5, 1.5, 0.0))


def open_ground_depth(sim):
    band, along = np.linspace(1.0, 1.2, 3), np.linspace(-0.3, 0.3, 4)
    return float(np.mean([depth_up(sim, band, along).mean(), depth_up(sim, -band, along).mean(),
                          depth_up(sim, along, band).mean(), depth_up(sim, along, -band).mean()]))


@pytest.fixture(scope="module")
def canopies():
    """A 1 x 1 m slab 0.6 m over the ground, on nothing: as a block (a canopy) and as a receiver."""
    out = {}
    for role in ("block", "receive"):
        slab = box_mesh("canopy", (-0.5, -0.5, 0.6), (0.5, 0.5, 0.7), sticks=[0] * 6 if role == "block" else None)
        out[role] = run([ground(), slab])
    return out


def test_block_canopy_shelters_the_ground_and_holds_no_snow(canopies):
    sim, stats = canopies["block"]
    xs = np.linspace(-0.3, 0.3, 13)  # 0.2 m from the canopy's edges
    under = depth_up(sim, xs, xs, z_hi=0.5)
    open_depth = open_ground_depth(sim)
    on_top = top_depth(sim, -0.4, 0.4, (0.5, 1.0))
    print(f"block canopy: under {under.mean():.5f} m (max {under.max():.5f}), open ground {open_depth:.4f} m, "
          f"on top {on_top:.5f} m, lost {sum(s['lost'] for s in stats)} of {sum(s['emitted'] for s in stats)}")
    assert open_depth == pytest.approx(SETTINGS["snowfall"] * FRAMES, rel=0.25)
    assert under.mean() <= 0.01 * open_depth
    assert on_top <= 0.25 * VOXEL  # nothing stays on its bare top
    assert sim.no_stick is not None and sim.no_stick.active_voxel_count > 0
    assert not sim.sticks_at([[0.0, 0.0, 0.7]])[0] and sim.sticks_at([[1.2, 0.0, 0.0]])[0]


def test_a_block_canopy_sheds_at_its_edges(canopies):
    ring, along = np.linspace(0.55, 0.7, 4), np.linspace(-0.3, 0.3, 7)  # ground 5-20 cm outside two edges

    def beside(sim):
        return float(np.mean([depth_up(sim, ring, along).mean(), depth_up(sim, -ring, along).mean()]))

    shed, kept = beside(canopies["block"][0]), beside(canopies["receive"][0])
    print(f"ground beside the canopy: {shed:.4f} m as a block, {kept:.4f} m as a receiver")
    assert shed >= 1.3 * kept
    assert sum(s["stuck"] for s in canopies["block"][1]) == 0  # none wanders on its top until out of steps


def test_receiving_canopy_holds_snow(canopies):
    sim, _ = canopies["receive"]
    on_top = top_depth(sim, -0.4, 0.4, (0.5, 1.0))
    blocked_top = top_depth(canopies["block"][0], -0.4, 0.4, (0.5, 1.0))
    print(f"receiving canopy: on top {on_top:.4f} m (as a block {blocked_top:.5f} m)")
    assert sim.no_stick is None
    assert on_top >= 0.7 * SETTINGS["snowfall"] * FRAMES
    assert blocked_top <= 0.05 * on_top


def depth_on_top(surface, solid, xs, ys, z_range):
    """Mean snow depth on the tops seen from above over xs x ys within z_range: phi_D's first crossing
    coming down minus phi_S's."""
    return float(np.nanmean(top_surface_height(surface, xs, ys, z_range, 0.002)
                            - top_surface_height(solid, xs, ys, z_range, 0.002)))


def test_a_masked_out_top_face_holds_no_snow():
    masked = [1] * 6
    masked[TOP] = 0
    sim, _ = run([ground(), box_mesh("masked", (-0.9, -0.3, 0.0), (-0.3, 0.3, 0.4), sticks=masked),
                  box_mesh("whole", (0.3, -0.3, 0.0), (0.9, 0.3, 0.4))])
    ys = np.linspace(-0.15, 0.15, 7)  # 0.15 m inside both boxes' tops
    masked_top = depth_on_top(sim.surface, sim.solid, np.linspace(-0.75, -0.45, 7), ys, (0.3, 0.8))
    whole_top = depth_on_top(sim.surface, sim.solid, np.linspace(0.45, 0.75, 7), ys, (0.3, 0.8))
    print(f"face mask: masked top {masked_top:.5f} m, whole top {whole_top:.4f} m")
    assert whole_top >= 0.7 * SETTINGS["snowfall"] * FRAMES
    assert masked_top <= 0.05 * whole_top


def _scene(objects, **settings):
    return sb_scene.scene_from_dict({"objects": objects, "settings": dict(
        {"voxel_size": VOXEL, "frames": FRAMES}, **SETTINGS, **settings)})


GROUND = {"name": "ground", "primitive": "box", "size": [3, 3, 0.2],
          "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.1], [0, 0, 0, 1]]}
CRATE = {"name": "crate", "primitive": "box", "size": [0.6, 0.6, 0.4],
         "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]}


def test_an_ignored_object_changes_nothing(tmp_path):
    alone = _scene([GROUND])
    with_ignored = _scene([GROUND, dict(CRATE, role="ignore")])
    assert [m.name for m in with_ignored.meshes()] == ["ground"]
    sb_bake.Bake.from_scene(alone, tmp_path / "a").run(0, FRAMES)
    sb_bake.Bake.from_scene(with_ignored, tmp_path / "b").run(0, FRAMES)
    a, _ = snowbuild.read_vdb(str(sb_bake.frame_path(tmp_path / "a", FRAMES)))
    b, _ = snowbuild.read_vdb(str(sb_bake.frame_path(tmp_path / "b", FRAMES)))
    xs = np.linspace(-0.2, 0.2, 9)
    grid = np.stack(np.meshgrid(xs, xs, np.linspace(-0.05, 0.2, 26)), -1).reshape(-1, 3)
    under = depth_on_top(b["surface"], b["solid"], xs, xs, (-0.1, 0.25))
    print(f"ignored crate: depth under it {under:.4f} m")
    assert under == pytest.approx(SETTINGS["snowfall"] * FRAMES, rel=0.25)
    assert np.array_equal(a["surface"].sample(grid), b["surface"].sample(grid))  # the same snow, bit for bit


def test_stick_weights_mask_faces_in_the_scene_format(tmp_path):
    # The crate's top corners are vertices 4-7 (scene.box_mesh): weight 0 there leaves its top (and its
    # sides, whose upper corners they are) without snow; the bottom face still "sticks", unseen.
    weights = [1, 1, 1, 1, 0, 0, 0, 0]
    sc = _scene([GROUND, dict(CRATE, stick_weights=weights)])
    crate = sc.objects[1]
    assert crate.sticks().tolist() == [True, False, False, False, False, False]
    assert sc.meshes()[1].non_sticking_faces == 5
    sb_bake.Bake.from_scene(sc, tmp_path / "c").run(0, FRAMES)
    grids, _ = snowbuild.read_vdb(str(sb_bake.frame_path(tmp_path / "c", FRAMES)))
    xs = np.linspace(-0.2, 0.2, 7)
    top = depth_on_top(grids["surface"], grids["solid"], xs, xs, (0.6, 1.0))
    print(f"crate with its top masked out (stick_weights): {top:.5f} m on top")
    assert top <= 0.25 * VOXEL


@pytest.mark.parametrize("obj, message", [
    (dict(CRATE, role="hold"), r"object 'crate': 'role' is 'hold' but must be one of 'receive', 'block', 'ignore'"),
    (dict(CRATE, role="block", stick_weights=[1] * 8), r"object 'crate': 'stick_weights' .* its role is 'block'; "
                                                       r"remove 'stick_weights' or make the role 'receive'"),
    (dict(CRATE, stick_weights=[1] * 7), r"object 'crate': 'stick_weights' has 7 values but the object has 8 "
                                         r"vertices; give one weight per vertex"),
    (dict(CRATE, stick_weights=[1] * 7 + [1.5]),
     r"object 'crate': 'stick_weights'\[7\] is 1.5; each weight must be on \[0, 1\]"),
    (dict(CRATE, stick_weights="top"),
     r"object 'crate': 'stick_weights' must be a list of numbers, one per vertex"),
    (dict(CRATE, stick_weights=[True] * 8), r"object 'crate': 'stick_weights' must be a list of numbers"),
])
def test_bad_roles_and_masks_are_refused_naming_the_object(obj, message):
    with pytest.raises(ValueError, match=message):
        _scene([GROUND, obj])


def test_a_scene_of_ignored_objects_is_refused():
    with pytest.raises(ValueError, match=r"every object's role is 'ignore'.*give at least one object the "
                                         r"role 'receive'"):
        _scene([dict(GROUND, role="ignore")])


def test_engine_refuses_a_sticks_list_of_the_wrong_length():
    v, q = box((0, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match=r"mesh 'b': its sticks list has 5 entries for 6 faces"):
        snowbuild.Mesh("b", v, quads=q, sticks=[1] * 5)


def test_digest_without_roles_is_unchanged_and_a_role_change_refuses_the_resume(tmp_path):
    plain = _scene([GROUND, CRATE])
    # An object that receives snow everywhere digests exactly as before roles existed: older caches resume.
    assert plain.digest() == sb_scene.geometry_digest([(o.name, *o.world_arrays()) for o in plain.objects])
    assert '"receive"' not in plain.digest()
    out = tmp_path / "cache"
    sb_bake.Bake.from_scene(plain, out).run(0, 1)
    blocked = _scene([GROUND, dict(CRATE, role="block")])
    with pytest.raises(sb_bake.CacheMismatch, match=r"'crate' changed role \(receive in the cache, block now\)"):
        sb_bake.Bake.from_scene(blocked, out).run(0, 2)
    ignored = _scene([GROUND, dict(CRATE, role="ignore")])
    with pytest.raises(sb_bake.CacheMismatch, match=r"'crate' changed role \(receive in the cache, ignore now\)"):
        sb_bake.Bake.from_scene(ignored, out).run(0, 2)
    masked = _scene([GROUND, dict(CRATE, stick_weights=[1, 1, 1, 1, 0, 0, 0, 0])])
    with pytest.raises(sb_bake.CacheMismatch, match=r"'crate' holds snow on other faces \(its face mask changed\)"):
        sb_bake.Bake.from_scene(masked, out).run(0, 2)
    # The same roles again: it resumes.
    assert sb_bake.Bake.from_scene(plain, out).run(0, 2).written == [2]


def test_a_block_bake_resumes_exactly(tmp_path):
    sc = _scene([GROUND, dict(CRATE, role="block")])
    sb_bake.Bake.from_scene(sc, tmp_path / "once").run(0, 2)
    sb_bake.Bake.from_scene(sc, tmp_path / "twice").run(0, 1)
    sb_bake.Bake.from_scene(sc, tmp_path / "twice").run(0, 2)
    a, _ = snowbuild.read_vdb(str(sb_bake.frame_path(tmp_path / "once", 2)))
    b, _ = snowbuild.read_vdb(str(sb_bake.frame_path(tmp_path / "twice", 2)))
    xs = np.linspace(-0.6, 0.6, 25)
    grid = np.stack(np.meshgrid(xs, xs, np.linspace(-0.05, 0.8, 35)), -1).reshape(-1, 3)
    assert np.array_equal(a["surface"].sample(grid), b["surface"].sample(grid))


def test_command_line_bakes_roles_and_refuses_a_changed_one(tmp_path):
    import json
    import os
    import subprocess
    import sys

    def write(objects):
        path = tmp_path / "scene.json"
        path.write_text(json.dumps({"objects": objects, "settings": dict(
            {"voxel_size": VOXEL, "frames": FRAMES}, **SETTINGS)}))
        return path

    def snowbuild_cmd(*args):
        return subprocess.run([sys.executable, "-m", "snowbuild", *map(str, args)], capture_output=True,
                              text=True, timeout=120, env=dict(os.environ))

    ghost = dict(CRATE, name="ghost", role="ignore")
    path = write([GROUND, dict(CRATE, role="block"), ghost])
    check = snowbuild_cmd("check", path)
    assert check.returncode == 0, check.stderr
    assert "object 'crate': primitive:box, 8 vertices, 0 triangles, 6 quads, area 1.68 m2, role block" in check.stdout
    assert "object 'ghost': primitive:box, role ignore (left out of the bake)" in check.stdout
    out = tmp_path / "frames"
    run = snowbuild_cmd("run", path, "--out", out)
    assert run.returncode == 0, run.stderr
    grids, _ = snowbuild.read_vdb(str(sb_bake.frame_path(out, FRAMES)))
    xs = np.linspace(-0.2, 0.2, 7)
    assert depth_on_top(grids["surface"], grids["solid"], xs, xs, (0.6, 1.0)) <= 0.25 * VOXEL
    path = write([GROUND, dict(CRATE, role="block"), dict(ghost, role="receive")])
    run = snowbuild_cmd("run", path, "--out", out, "--frames", FRAMES + 1)
    assert run.returncode == 2
    assert "'ghost' changed role (ignore in the cache, receive now)" in run.stderr


def test_snow_shed_by_a_wide_level_block_roof_leaves_it():
    # Shed snow on level ground keeps going the way it went (PackageTracer's downhill): as a random walk
    # it needed ~(half-width / voxel)^2 steps to leave a level face, so a 5 m roof at 4 cm voxels (62
    # voxels to an edge: ~3,900 steps against the 5,000 a package may take) lost much of its snow as
    # out of steps: 194 of 2,090 packages (9.3%). Walking on: 0.
    roof = box_mesh("roof", (-2.5, -2.5, 0.5), (2.5, 2.5, 0.6), sticks=[0] * 6)
    floor = box_mesh("floor", (-3.0, -3.0, -0.2), (3.0, 3.0, 0.0))
    sim, stats = run([floor, roof], frames=1)
    stuck = sum(s["stuck"] for s in stats)
    emitted = sum(s["emitted"] for s in stats)
    on_roof = top_depth(sim, -2.0, 2.0, (0.55, 0.9))
    print(f"wide block roof: {stuck} of {emitted} packages out of steps, {100 * on_roof:.2f} cm on the roof")
    assert stuck <= 0.001 * emitted
    assert on_roof < 0.002
