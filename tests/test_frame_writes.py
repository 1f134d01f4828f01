"""A bake writes each frame's files while the next frame runs (Bake._run_frame_writing): the files and the
reports come out as before, in order, each frame on disk before it is reported; a failed write or a cancel
stops the frame running beside it before the bake returns."""

import os
import threading

import numpy as np
import pytest

import snowbuild
from snowbuild import bake, scene

DATA = os.path.join(os.path.dirname(__file__), "data")
SCENE = os.path.join(DATA, "box_on_plane.json")


def samples(grid):
    lo, hi = grid.bounds()
    axes = [np.linspace(lo[i], hi[i], 41) for i in range(3)]
    return np.asarray(grid.sample(np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)))


def frame_threads():
    return [t for t in threading.enumerate() if t.name == "snowbuild-frame" and t.is_alive()]


@pytest.fixture
def watched_writes(monkeypatch):
    """Each frame written: (frame, whether a frame of the simulation was running meanwhile, and whether
    every frame before it was on disk and reported already)."""
    original, seen = bake.Bake._write_frame, []

    def write(self, snap):
        reported = [p.frame for p in self.reports if p.kind == "frame"]
        seen.append((snap.frame, bool(frame_threads()), reported == list(range(snap.frame))))
        return original(self, snap)

    monkeypatch.setattr(bake.Bake, "_write_frame", write)
    return seen


def make_bake(out, **kwargs):
    b = bake.Bake.from_scene(scene.load_scene(SCENE), out, progress=lambda p: b.reports.append(p), **kwargs)
    b.reports = []
    return b


def test_each_frame_is_written_while_the_next_one_runs_and_reported_in_order(tmp_path, watched_writes):
    b = make_bake(tmp_path / "cache")
    result = b.run(1, 3)
    assert result.written == [0, 1, 2, 3]
    # Frames 0..2 beside frames 1..3; the last one alone, before the bake returns.
    assert watched_writes == [(0, True, True), (1, True, True), (2, True, True), (3, False, True)]
    assert [p.frame for p in b.reports if p.kind == "frame"] == [0, 1, 2, 3]
    assert bake.cached_frames(tmp_path / "cache") == 3
    assert not frame_threads()


def test_the_same_bake_written_one_frame_at_a_time_makes_the_same_files(tmp_path, monkeypatch):
    beside = tmp_path / "beside"
    make_bake(beside).run(1, 3)
    monkeypatch.setattr(bake, "OVERLAP_MAX_VOXELS", 0)  # every frame's grids are "too large" to overlap
    alone = tmp_path / "alone"
    make_bake(alone).run(1, 3)
    for n in range(4):
        a, b = snowbuild.read_vdb(bake.frame_path(beside, n))[0], snowbuild.read_vdb(bake.frame_path(alone, n))[0]
        assert sorted(a) == sorted(b) == ["snow", "solid", "surface"]
        for name in a:
            assert a[name].active_voxel_count == b[name].active_voxel_count
            if not a[name].is_empty:
                assert np.array_equal(samples(a[name]), samples(b[name])), (n, name)
    assert a["snow"].active_voxel_count > 0


def test_frames_too_large_to_write_beside_the_next_are_written_first(tmp_path, watched_writes, monkeypatch):
    monkeypatch.setattr(bake, "OVERLAP_MAX_VOXELS", 0)
    assert make_bake(tmp_path / "cache").run(1, 2).written == [0, 1, 2]
    assert watched_writes == [(0, False, True), (1, False, True), (2, False, True)]


def test_a_failed_write_cancels_the_frame_beside_it_and_returns_once_it_has_ended(tmp_path, monkeypatch):
    original = bake.Bake._write_frame

    def full_disk_at_frame_1(self, snap):
        if snap.frame == 1:
            assert frame_threads()  # frame 2 runs meanwhile
            raise OSError(28, "cannot write snow_0001.vdb: No space left on device")
        return original(self, snap)

    monkeypatch.setattr(bake.Bake, "_write_frame", full_disk_at_frame_1)
    interrupter = snowbuild.Interrupter()
    with pytest.raises(OSError, match="No space left"):
        make_bake(tmp_path / "cache", interrupter=interrupter).run(1, 4)
    assert interrupter.canceled  # so frame 2 stopped instead of running to its end
    assert not frame_threads()
    assert bake.cached_frames(tmp_path / "cache") == 0


def test_a_cancel_while_a_frame_is_written_keeps_that_frame_and_stops_the_next(tmp_path, monkeypatch):
    original, interrupter = bake.Bake._write_frame, snowbuild.Interrupter()

    def cancel_while_writing_frame_1(self, snap):
        if snap.frame == 1:
            interrupter.cancel()
        return original(self, snap)

    monkeypatch.setattr(bake.Bake, "_write_frame", cancel_while_writing_frame_1)
    b = make_bake(tmp_path / "cache", interrupter=interrupter)
    result = b.run(1, 4)
    assert result.canceled and result.canceled_at == 2 and result.written == [0, 1]
    assert [p.kind for p in b.reports][-1] == "canceled"
    assert bake.cached_frames(tmp_path / "cache") == 1
    assert not frame_threads()
