"""Fidelity scenes for snow buildup: shelter, slope stability, flat-ground depth, sphere caps and volume
accounting, measured as plain dicts (no asserts; tests/test_fidelity.py holds the acceptance criteria).

Every scene takes a deposit rule name: "<default>" leaves BuildupSettings().deposit_domain as it is,
any other name is set as deposit_domain. Run as a script for a markdown table:

    PYTHONPATH=build/python:tests /usr/bin/python3 tests/fidelity.py [--rule NAME] [--quick] [--pictures DIR]

scripts/bench.sh runs it with pictures for the default rule and the paper's (out/bench/fidelity/).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import snowbuild
from conftest import box, uv_sphere  # the test tier's procedural meshes

DEFAULT = "<default>"
RULES = [DEFAULT, "package_sphere"]
PICTURES = None  # a folder: each scene also writes a depth picture there (main's --pictures)


def picture(sim, name, rule, xs, ys, upward=False):
    """A depth PNG of the scene: seen from above, or (upward) measured up from the ground, which a roof
    does not hide. Written only when PICTURES is set."""
    if PICTURES is None:
        return
    import os
    from snowbuild.analysis import snow_depth_map
    from snowbuild.images import write_depth_png
    os.makedirs(PICTURES, exist_ok=True)
    if upward:
        depth = depth_up(sim, xs, ys).reshape(len(ys), len(xs))
    else:
        lo, hi = sim.surface.bounds()
        depth = snow_depth_map(sim.surface, sim.solid, xs, ys, (lo[2] - 0.1, hi[2] + 0.1), sim.surface.voxel_size / 4)
    slug = name.replace(" ", "_").replace("=", "").replace("deg", "").replace(".", "p")
    write_depth_png(os.path.join(PICTURES, f"{slug}-{resolve_rule(rule)}.png"), np.clip(depth, 0, None), scale=2)


# ---- meshes and runs -------------------------------------------------------------------------------

def box_mesh(name, lo, hi):
    v, q = box(lo, hi)
    return snowbuild.Mesh(name, v, quads=q)


def resolve_rule(rule):
    """The deposit_domain name a rule stands for ("<default>" -> whatever BuildupSettings() has)."""
    return snowbuild.BuildupSettings().deposit_domain if rule == DEFAULT else rule


def make_sim(meshes, voxel, rule, **settings):
    s = snowbuild.BuildupSettings()
    if rule != DEFAULT:
        s.deposit_domain = rule
    for key, value in settings.items():
        setattr(s, key, value)
    solid = snowbuild.scan_convert(meshes, voxel, half_width=snowbuild.required_half_width(s.radius, voxel))
    return snowbuild.Simulation(solid, s)


def snow_volume(sim):
    return sim.surface.volume() - sim.solid.volume()


def run_frames(sim, frames):
    """Run frames; return the summed stats and the volume accounting (item f)."""
    start = snow_volume(sim)
    stats = [sim.run_frame() for _ in range(frames)]
    grown = snow_volume(sim) - start
    # .get: an older build (a baseline for before/after pictures) lacks blocked and crossings.
    summed = {k: sum(s.get(k, 0) for s in stats) for k in ("emitted", "deposits", "lost", "remainders", "entrained",
                                                           "blocked", "crossings", "volume_emitted",
                                                           "volume_added", "volume_lost", "volume_discarded")}
    added = summed["volume_added"]
    # Relative to what was added, floored at 5% of what was emitted: on a plate too steep to hold snow
    # almost nothing is added, and a ratio of two near-zero numbers says nothing about the accounting.
    scale = max(added, 0.05 * summed["volume_emitted"])
    summed.update(volume_grown=grown, volume_error=(grown - added) / scale if scale > 0 else 0.0)
    return summed


# ---- measurements ----------------------------------------------------------------------------------

def _first_crossing_up(level_set, pts_xy, zs):
    """Height of the first phi > 0 going up each column from zs[0] (linear interpolation); zs[-1] if none."""
    out = np.empty(len(pts_xy))
    chunk = max(1, 400_000 // len(zs))
    for i in range(0, len(pts_xy), chunk):
        xy = pts_xy[i:i + chunk]
        p = np.empty((len(xy), len(zs), 3))
        p[..., 0], p[..., 1], p[..., 2] = xy[:, None, 0], xy[:, None, 1], zs[None, :]
        phi = level_set.sample(p.reshape(-1, 3)).reshape(len(xy), len(zs)).astype(float)
        outside = phi > 0
        k = np.argmax(outside, axis=1)
        found = outside.any(axis=1) & (k > 0)
        k = np.clip(k, 1, len(zs) - 1)
        rows = np.arange(len(xy))
        below, above = phi[rows, k - 1], phi[rows, k]  # below <= 0 < above
        t = -below / np.where(above - below == 0, 1.0, above - below)
        out[i:i + chunk] = np.where(found, zs[k - 1] + t * (zs[k] - zs[k - 1]), zs[-1])
    return out


def depth_up(sim, xs, ys, z_lo=-0.05, z_hi=0.6, dz=0.002):
    """Snow depth on ground whose top is near z = 0, measured upward from inside the ground (so a roof
    above does not hide it): first crossing of phi_D > 0 minus first crossing of phi_S > 0, per column."""
    gx, gy = np.meshgrid(np.asarray(xs, float), np.asarray(ys, float))
    xy = np.c_[gx.ravel(), gy.ravel()]
    zs = np.arange(z_lo, z_hi + dz / 2, dz)
    return _first_crossing_up(sim.surface, xy, zs) - _first_crossing_up(sim.solid, xy, zs)


def cap_depth(sim, polar_deg, n_az=36):
    """Mean snow depth along the outward normal of a unit sphere at a polar angle, over n_az azimuths."""
    ph, az = np.radians(polar_deg), np.linspace(0, 2 * np.pi, n_az, endpoint=False)
    dirs = np.c_[np.sin(ph) * np.cos(az), np.sin(ph) * np.sin(az), np.full(n_az, np.cos(ph))]
    radii = np.linspace(1.0, 1.4, 801)
    phi = sim.surface.sample((dirs[:, None, :] * radii[None, :, None]).reshape(-1, 3)).reshape(n_az, -1)
    return float(np.mean(radii[np.argmax(phi > 0, axis=1)] - 1.0))


def _timed(fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        result = fn(*args, **kwargs)
        result["seconds"] = time.perf_counter() - t0
        return result
    wrapper.__name__, wrapper.__doc__ = fn.__name__, fn.__doc__
    return wrapper


# ---- scenes ----------------------------------------------------------------------------------------

TUNNEL = dict(ground_x=2.0, ground_y=2.0, gap=1.0, height=0.8, length=3.0, roof=0.1)


@_timed
def tunnel(wall_thickness, rule, frames=6, voxel=0.025):
    """Two walls and a roof over a ground slab; depth on the ground inside vs on open ground.

    Ground 4 x 4 m (x, y in [-2, 2], top at z = 0, 0.2 m thick), walls 0.8 m high and 3 m long along Y
    with a 1.0 m gap between them, roof 0.1 m thick spanning both. The ground is 4 m (not 3) across the
    tunnel so that the open ground measured lies 0.5 m from both the tunnel and the ground's edges
    (deposit remainders hop up to ~10 r = 0.5 m).
    """
    g, t = TUNNEL, wall_thickness
    half_gap, half_len = g["gap"] / 2, g["length"] / 2
    outer = half_gap + t
    meshes = [box_mesh("ground", (-g["ground_x"], -g["ground_y"], -0.2), (g["ground_x"], g["ground_y"], 0.0)),
              box_mesh("wall_w", (-outer, -half_len, 0.0), (-half_gap, half_len, g["height"])),
              box_mesh("wall_e", (half_gap, -half_len, 0.0), (outer, half_len, g["height"])),
              box_mesh("roof", (-outer, -half_len, g["height"]), (outer, half_len, g["height"] + g["roof"]))]
    sim = make_sim(meshes, voxel, rule, radius=0.05, snowfall=0.025, temperature=-5.0, seed=11)
    acc = run_frames(sim, frames)
    inset = half_gap - 1.5 * voxel  # more than one voxel from the walls
    inside = depth_up(sim, np.linspace(-inset, inset, 15), np.linspace(-(half_len - 0.3), half_len - 0.3, 41))
    open_xs = np.linspace(outer + 0.5, g["ground_x"] - 0.5, 6)  # >= 0.5 m from the tunnel and the edge
    open_xs = np.r_[-open_xs, open_xs]
    open_ground = depth_up(sim, open_xs, np.linspace(-1.0, 1.0, 21))
    expected = 0.025 * frames
    grid = np.arange(-g["ground_x"] + 0.01, g["ground_x"], 0.02)
    picture(sim, f"tunnel t={t:g}", rule, grid, grid, upward=True)
    return dict(scene=f"tunnel t={t:g}", rule=resolve_rule(rule), wall_thickness=t, frames=frames,
                depth_inside=float(inside.mean()), depth_inside_max=float(inside.max()),
                depth_open=float(open_ground.mean()), expected_open=expected,
                fraction=float(inside.mean() / open_ground.mean()), **acc)


@_timed
def slab_on_legs(rule, frames=6):
    """The scene of test_buildup.test_sheltered_ground_under_a_slab_gets_almost_no_snow: a 1.5 m slab
    0.5 m up on four legs over a 2.8 m ground slab; depth under the slab's middle vs open ground."""
    legs = [box_mesh(f"leg{i}", (x - 0.05, y - 0.05, 0.0), (x + 0.05, y + 0.05, 0.5))
            for i, (x, y) in enumerate((x, y) for x in (-0.6, 0.6) for y in (-0.6, 0.6))]
    meshes = [box_mesh("ground", (-1.4, -1.4, -0.2), (1.4, 1.4, 0.0))] + legs
    meshes.append(box_mesh("slab", (-0.75, -0.75, 0.5), (0.75, 0.75, 0.6)))
    sim = make_sim(meshes, 0.025, rule, radius=0.03, snowfall=0.02, temperature=-5.0, seed=4)
    acc = run_frames(sim, frames)
    xs = np.linspace(-0.45, 0.45, 19)  # more than 0.3 m from the slab's edges at +-0.75
    under = depth_up(sim, xs, xs, z_hi=0.45)
    band = np.linspace(0.95, 1.15, 5)  # 0.2 m from the slab, 0.25 m from the ground's edge: as the test
    along = np.linspace(-0.3, 0.3, 7)
    open_ground = np.concatenate([depth_up(sim, band, along), depth_up(sim, -band, along),
                                  depth_up(sim, along, band), depth_up(sim, along, -band)], axis=None)
    grid = np.arange(-1.39, 1.4, 0.02)
    picture(sim, "slab on legs", rule, grid, grid, upward=True)
    return dict(scene="slab on legs", rule=resolve_rule(rule), frames=frames,
                depth_inside=float(under.mean()), depth_inside_max=float(under.max()),
                depth_open=float(open_ground.mean()), expected_open=0.02 * frames,
                fraction=float(under.mean() / open_ground.mean()), **acc)


PLATE = dict(width=0.8, length=1.2, thickness=0.04)
PLATE_CAP_CLEARANCE = 0.3  # m below the high edge left out of kept_face


def _rotation_x(deg):
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _top_face_snow(sim, slope_deg, margin=0.1, height=0.4, step=None, below_top=0.0, p=PLATE):
    """Snow volume standing on the plate's top face, integrated in the plate's own frame (u along X,
    v up the slope, w along the top face's normal): w above the top face, v up to the high end (so snow
    resting on the 4 cm end face, which faces almost straight up on a steep plate, is not counted),
    u and the low end with a margin for overhangs. Smeared-Heaviside sum of phi_D on a grid of dx/2."""
    h = step or sim.surface.voxel_size / 2
    half_t = p["thickness"] / 2
    u = np.arange(-p["width"] / 2 - margin + h / 2, p["width"] / 2 + margin, h)
    v = np.arange(-p["length"] / 2 - margin + h / 2, p["length"] / 2 - below_top, h)
    w = np.arange(half_t + h / 2, half_t + height, h)
    rot = _rotation_x(slope_deg)
    total = 0.0
    for vi in range(0, len(v), 16):
        U, V, W = np.meshgrid(u, v[vi:vi + 16], w, indexing="ij")
        pts = np.stack([U.ravel(), V.ravel(), W.ravel()], -1) @ rot.T
        phi = sim.surface.sample(pts).astype(float)
        total += float(np.clip(0.5 - phi / h, 0.0, 1.0).sum()) * h**3
    return total


def plate_stable_maximum(slope_deg, limit_deg, fall, width=PLATE["width"], length=PLATE["length"], step=0.005):
    """The share of a vertical snowfall of depth @a fall on the plate's top face that the angle of repose
    lets stay where it fell: the highest snow surface z(x, y) over the face's horizontal projection P with
    |grad z| <= tan(limit), no higher than the plate plus the fall, and down to the plate at P's edges
    (no snow stands on air beyond them): z = min(plate + fall, min over edge points b of plate(b) +
    tan(limit) |x - b|). Its ramps at the edges are what a stable layer must lose: snow that lands on one
    slides off. (It can be exceeded only by snow standing steeper than the limit, or moved uphill.)"""
    tan_p, tan_l = np.tan(np.radians(slope_deg)), np.tan(np.radians(limit_deg))
    half_w, half_l = width / 2, length * np.cos(np.radians(slope_deg)) / 2
    x = np.arange(-half_w + step / 2, half_w, step)
    y = np.arange(-half_l + step / 2, half_l, step)
    X, Y = np.meshgrid(x, y, indexing="ij")
    edge_x = np.concatenate([x, x, np.full_like(y, -half_w), np.full_like(y, half_w)])
    edge_y = np.concatenate([np.full_like(x, -half_l), np.full_like(x, half_l), y, y])
    ramp = np.full(X.shape, np.inf)
    for bx, by in zip(edge_x, edge_y):
        np.minimum(ramp, by * tan_p + tan_l * np.hypot(X - bx, Y - by), out=ramp)
    plate_z = Y * tan_p
    return float(np.minimum(plate_z + fall, ramp).sum() - plate_z.sum()) / (fall * X.size)


def cap_edge_bound(limit_deg, depth, radius):
    """The polar angle (degrees) past which a stable layer at least @a depth thick cannot reach on a
    sphere of @a radius: its surface may tilt no more than the limit, so on the sphere, whose own tilt is
    the polar angle a, its thickness can fall off no faster than radius * tan(limit - a) per radian, and
    to end at the limit it is at most radius * (limit - a)^2 / 2 thick at a."""
    return limit_deg - np.degrees(np.sqrt(2.0 * depth / radius))


@_timed
def plate(slope_deg, temperature, rule, frames=6, voxel=0.01, radius=0.03, scale=1.0):
    """A 0.8 x 1.2 x 0.04 m plate, no ground, tilted slope_deg about X; the fraction of the snow falling
    on its top face's horizontal projection that stays.

    kept = (V(phi_D) - V(phi_S)) / (snowfall * frames * 0.8 * 1.2 * cos(slope)), as the brief defines it;
    kept_top counts only the snow standing on the top face (see _top_face_snow): on a steep plate the
    high end face (0.8 x 0.04 m) faces nearly straight up and legitimately holds snow, which the plain
    ratio counts against a projected top face of only 0.8 x 1.2 x cos(slope)."""
    p = dict(PLATE, width=PLATE["width"] * scale, length=PLATE["length"] * scale)
    v, q = box((-p["width"] / 2, -p["length"] / 2, -p["thickness"] / 2),
               (p["width"] / 2, p["length"] / 2, p["thickness"] / 2))
    mesh = snowbuild.Mesh("plate", v @ _rotation_x(slope_deg).T, quads=q)
    snowfall = 0.02
    sim = make_sim([mesh], voxel, rule, radius=radius, snowfall=snowfall, temperature=temperature, seed=7)
    acc = run_frames(sim, frames)
    cos = np.cos(np.radians(slope_deg))
    falling = snowfall * frames * p["width"] * p["length"] * cos
    # The emitter covers the objects' footprint box, which also holds the end face's projection.
    footprint = p["width"] * (p["length"] * cos + p["thickness"] * np.sin(np.radians(slope_deg)))
    limit = 90.0 - snowbuild.angle_of_repose(temperature)
    picture(sim, f"plate {slope_deg:g} deg {temperature:g} C" + ("" if scale == 1.0 else f" x{scale:g}"), rule,
            np.arange(-0.5, 0.5, 0.005) * scale, np.arange(-0.7, 0.7, 0.005) * scale)
    name = f"plate {slope_deg:g} deg {temperature:g} C" + ("" if scale == 1.0 else f" x{scale:g}")
    return dict(scene=name, rule=resolve_rule(rule),
                slope=slope_deg, temperature=temperature, limit=limit, frames=frames, voxel=voxel,
                kept=snow_volume(sim) / falling, kept_top=_top_face_snow(sim, slope_deg, p=p) / falling,
                # The share of what fell that stays: the emitter covers the footprint of the plate and
                # its snow, so every package emitted fell on the plate (or on snow it holds).
                kept_emitted=acc["volume_added"] / acc["volume_emitted"],
                stable_max=plate_stable_maximum(slope_deg, limit, snowfall * frames, p["width"], p["length"]),
                # Snow on the top face away from its high edge, whose level 4 cm end face holds a ridge
                # cap of stable snow; on a steep plate the cap's stable flank runs ~5x its height down
                # the face (the face is only 5-10 deg steeper than the flank may be).
                kept_face=_top_face_snow(sim, slope_deg, below_top=PLATE_CAP_CLEARANCE, p=p) /
                          (falling * (1.0 - PLATE_CAP_CLEARANCE / p["length"])),
                emitted_depth=acc["volume_emitted"] / footprint / frames, **acc)


def large_plate(slope_deg, temperature, rule, frames=6):
    """plate() at twice the size, 1.6 x 2.4 m: its edge ramps take half the share of its snow."""
    return plate(slope_deg, temperature, rule, frames, scale=2.0)


@_timed
def flat_ground(rule, frames=6):
    """test_buildup's flat_run scene: a 2.5 m ground slab; mean depth over the inner 1.2 m square
    relative to snowfall x frames."""
    sim = make_sim([box_mesh("ground", (-1.25, -1.25, -0.2), (1.25, 1.25, 0.0))], 0.02, rule,
                   radius=0.05, snowfall=0.03, temperature=-5.0, seed=3)
    acc = run_frames(sim, frames)
    xs = np.linspace(-0.6, 0.6, 25)
    depth = depth_up(sim, xs, xs)
    expected = 0.03 * frames
    picture(sim, "flat ground", rule, np.arange(-1.35, 1.36, 0.01), np.arange(-1.35, 1.36, 0.01))
    return dict(scene="flat ground", rule=resolve_rule(rule), frames=frames, depth=float(depth.mean()),
                depth_cov=float(depth.std() / depth.mean()), expected=expected,
                ratio=float(depth.mean() / expected), **acc)


@_timed
def sphere_cap(temperature, rule, frames=8):
    """test_buildup's sphere_run scene: a unit sphere at 2/128 m voxels; where the cap ends."""
    v, t, q = uv_sphere(1.0, rings=64, segments=128)
    sim = make_sim([snowbuild.Mesh("sphere", v, t, q)], 2.0 / 128, rule, radius=0.05, snowfall=0.02,
                   temperature=temperature, seed=1)
    acc = run_frames(sim, frames)
    dx = sim.surface.voxel_size
    polar = np.arange(0.0, 100.0, 1.0)
    depths = np.array([cap_depth(sim, p) for p in polar])
    limit = 90.0 - snowbuild.angle_of_repose(temperature)
    thin = np.nonzero(depths > 0.1 * dx)[0]
    full = np.nonzero(depths >= dx)[0]
    below = np.nonzero(depths < dx)[0]
    picture(sim, f"sphere {temperature:g} C", rule, np.arange(-1.2, 1.21, 0.01), np.arange(-1.2, 1.21, 0.01))
    return dict(scene=f"sphere {temperature:g} C", rule=resolve_rule(rule), temperature=temperature,
                limit=limit, frames=frames,
                edge=float(polar[thin.max()]) if len(thin) else float("nan"),  # last > 0.1 voxel
                edge_1vx=float(polar[full.max()]) if len(full) else float("nan"),  # last >= 1 voxel
                first_below_1vx=float(polar[below.min()]) if len(below) else float("nan"),
                pole_depth=float(depths[:31].mean()), dx=dx, edge_1vx_bound=float(cap_edge_bound(limit, dx, 1.0)),
                **acc)


# ---- the table -------------------------------------------------------------------------------------

def plate_slopes(temperature):
    limit = 90.0 - snowbuild.angle_of_repose(temperature)
    return [0.0, 20.0, 35.0, round(limit - 10.0, 2), round(limit + 5.0, 2), 85.0]


def all_runs(rule, quick=False):
    frames = 3 if quick else 6
    yield tunnel(0.1, rule, frames)
    if not quick:
        yield tunnel(0.3, rule, frames)
    yield slab_on_legs(rule, frames)
    for temperature in (-5.0, -15.0):
        slopes = plate_slopes(temperature)
        for slope in (slopes[::3] if quick else slopes):
            yield plate(slope, temperature, rule, frames)
        if not quick:
            yield large_plate(slopes[3], temperature, rule, frames)
    yield flat_ground(rule, frames)
    for temperature in ((-8.0,) if quick else (-2.0, -8.0)):
        yield sphere_cap(temperature, rule, 4 if quick else 8)


def describe(r):
    if r["scene"].startswith(("tunnel", "slab")):
        return (f"inside {r['depth_inside'] * 1000:.2f} mm (max {r['depth_inside_max'] * 1000:.1f}), "
                f"open {r['depth_open'] * 1000:.1f} mm (snowfall x frames {r['expected_open'] * 1000:.0f}), "
                f"**inside/open {100 * r['fraction']:.2f}%**")
    if r["scene"].startswith("plate"):
        return (f"limit {r['limit']:.2f}; **kept {100 * r['kept_emitted']:.1f}% of what fell** (the angle of repose "
                f"lets {100 * r.get('stable_max', float('nan')):.1f}% stay), on the face "
                f"{100 * r['kept_face']:.1f}%; V/fall {100 * r['kept']:.1f}%, top face {100 * r['kept_top']:.1f}%; "
                f"emitted {r['volume_emitted'] * 1000:.2f} L (= {r['emitted_depth'] * 1000:.1f} mm/frame over the "
                f"footprint), added {r['volume_added'] * 1000:.2f} L, lost {r['volume_lost'] * 1000:.2f} L")
    if r["scene"].startswith("flat"):
        return (f"depth {r['depth'] * 1000:.1f} mm vs {r['expected'] * 1000:.0f} mm: **{100 * r['ratio']:.1f}%**, "
                f"CoV {r['depth_cov']:.3f}")
    return (f"limit {r['limit']:.2f}; **cap edge {r['edge']:.0f}** (>0.1 vx), last >=1 vx {r['edge_1vx']:.0f} "
            f"(a stable layer that thick reaches {r.get('edge_1vx_bound', float('nan')):.1f}), "
            f"first <1 vx {r['first_below_1vx']:.0f}; pole (0-30) depth {r['pole_depth'] * 1000:.1f} mm")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rule", action="append", help="deposit rule (repeatable); default: "
                        "<default>, package_sphere, fit_volume")
    parser.add_argument("--quick", action="store_true", help="fewer frames and scenes")
    parser.add_argument("--pictures", metavar="DIR", help="also write a depth picture of each scene there")
    args = parser.parse_args(argv)
    global PICTURES
    PICTURES = args.pictures
    rules, seen = [], set()
    for rule in args.rule or [DEFAULT, "package_sphere", "fit_volume"]:
        name = resolve_rule(rule)
        if name not in seen:
            seen.add(name)
            rules.append(rule)
    print(f"snowbuild {snowbuild.__version__}; default deposit_domain = {resolve_rule(DEFAULT)!r}\n")
    print("| rule | scene | measurement | volume error (grown vs added) | time (s) |")
    print("|---|---|---|---|---|")
    for rule in rules:
        for r in all_runs(rule, args.quick):
            print(f"| {r['rule']} | {r['scene']} | {describe(r)} | {100 * r['volume_error']:+.2f}% "
                  f"| {r['seconds']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
