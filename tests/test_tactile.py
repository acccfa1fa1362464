"""Baxter's tactile pads (plugins/robots/baxter.py ``taxels``): the contact points an
engine reports for one pad and sample are one contact patch, spread over the sensed
4 x 7 grid that spans the pad's whole contact face. No simulation here (the kitting
tests check a held box in pybullet)."""
import numpy as np
import pytest
from scipy.stats import norm

from plugins.robots.baxter import Baxter, taxels

SIZE, GRID = Baxter.pad_size, Baxter.pad_grid
SX, SY = SIZE
NX, NY = GRID
PAD_AREA = SX * SY
TAXEL_AREA = PAD_AREA / (NX * NY)
SPREAD = Baxter().tactile_spread


def rect(x0, x1, y0, y1):
    """The four corners (4, 3) of an axis-aligned rectangle in the pad frame, m."""
    return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])


# the corners pybullet reported for the metal block held flat (kitting, seed 0): just
# beyond the 16 x 37 mm face, the 20 N grip split unevenly, one corner carrying nothing
FACE = np.array([[-8.0, -18.47, -0.01], [8.0, 18.52, 0.0], [8.0, -18.48, -0.01], [-8.0, 18.53, 0.0]]) * 1e-3
FACE_F = np.array([12.7, 6.91, 0.0, 0.38])


def test_the_grid_spans_the_pads_contact_face():
    """The sensed area is the pad's collision face in the generated model (16 x 37 mm,
    the package's finger tip cylinder made flat)."""
    import xml.etree.ElementTree as ET

    root = ET.parse(Baxter().urdf_path()).getroot()
    for link in Baxter.pads.values():
        el = next(e for e in root.findall("link") if e.get("name") == link)
        size = [float(v) for v in el.find("collision/geometry/box").get("size").split()]
        assert size[:2] == pytest.approx(list(SIZE))  # x across, y along the finger; z the pad's depth


@pytest.mark.parametrize("spread", [0.0, SPREAD])
def test_a_face_covering_the_pad_loads_every_taxel_alike(spread):
    p = taxels(FACE, FACE_F, SIZE, GRID, spread)
    F = FACE_F.sum()
    assert p == pytest.approx(np.full(NX * NY, F / PAD_AREA), rel=0.01)
    assert p.sum() * TAXEL_AREA == pytest.approx(F, rel=0.01)
    # pybullet at times keeps 3 of the 4 corners: the same rectangle
    p3 = taxels(FACE[[0, 1, 2]], FACE_F[[0, 1, 2]], SIZE, GRID, spread)
    assert p3 == pytest.approx(np.full(NX * NY, FACE_F[[0, 1, 2]].sum() / PAD_AREA), rel=0.01)


def test_a_patch_on_half_the_pad_loads_that_half_only():
    F = 10.0
    p = taxels(rect(-SX / 2, 0.0, -SY / 2, SY / 2), np.full(4, F / 4), SIZE, GRID, 0.0).reshape(NY, NX)
    assert p[:, :2] == pytest.approx(np.full((NY, 2), F / (PAD_AREA / 2)), rel=1e-9)
    assert not p[:, 2:].any()
    # with the blur, the other half gets only what spreads over the middle line
    pb = taxels(rect(-SX / 2, 0.0, -SY / 2, SY / 2), np.full(4, F / 4), SIZE, GRID, SPREAD).reshape(NY, NX)
    assert pb.sum() * TAXEL_AREA == pytest.approx(F)
    assert pb[:, 3].max() < 0.01 * pb[:, 0].min() and pb[:, 2].max() < pb[:, 1].min()


def test_a_triangle_keeps_its_own_area():
    """Three points with no right angle are a triangular patch, not a rectangle."""
    tri = np.array([[-SX / 2, -SY / 2, 0.0], [SX / 2, -SY / 2, 0.0], [0.0, SY / 2, 0.0]])
    p = taxels(tri, np.ones(3), SIZE, GRID, 0.0).reshape(NY, NX)
    assert p.sum() * TAXEL_AREA == pytest.approx(3.0)
    assert p[0].mean() > 5 * p[-1].mean()  # wide at the base, narrow at the apex
    assert p[-1, 0] == 0.0 and p[-1, 1] > 0.0


def test_a_line_contact_spreads_along_the_line():
    """Two points (or several on a line: a cylinder along the finger) spread the force
    along the segment between them, by length per taxel."""
    pitch_y = SY / NY
    x = -SX / 2 + 2.5 * SX / NX  # the middle of column 2
    y0, y1 = -SY / 2 + pitch_y, -SY / 2 + 5 * pitch_y  # rows 1 to 4 whole
    for pts, f in (([[x, y0, 0.0], [x, y1, 0.0]], [9.0, 3.0]),
                   ([[x, y0, 0.0], [x, 0.5 * (y0 + y1), 0.0], [x, y1, 0.0]], [2.0, 8.0, 2.0])):
        p = taxels(np.array(pts), np.array(f), SIZE, GRID, 0.0).reshape(NY, NX)
        assert p[1:5, 2] * TAXEL_AREA == pytest.approx(np.full(4, 12.0 / 4), rel=0.01)
        assert p.sum() * TAXEL_AREA == pytest.approx(12.0)
        assert np.count_nonzero(p) == 4
    # with the blur: whole, and centred on the line's column
    p = taxels(np.array([[x, y0, 0.0], [x, y1, 0.0]]), np.array([9.0, 3.0]), SIZE, GRID, SPREAD).reshape(NY, NX)
    assert p.sum() * TAXEL_AREA == pytest.approx(12.0)
    assert np.argmax(p[3]) == 2 and p[0].max() < p[1].max()


@pytest.mark.parametrize("spread", [0.0, SPREAD])
def test_only_the_part_on_the_pad_is_sensed(spread):
    """The force sensed is the total times the share of the patch (or line) on the pad."""
    F = 8.0
    # 16 x 40 mm, of which 12 x 28.5 mm on the pad (x > 8 mm and y > 18.5 mm off it)
    p = taxels(rect(-0.004, 0.012, -0.010, 0.030), np.full(4, F / 4), SIZE, GRID, spread)
    assert p.sum() * TAXEL_AREA == pytest.approx(F * (12 * 28.5) / (16 * 40), rel=0.02)
    # a line from the middle to 10 mm beyond the tip end: 18.5 of 28.5 mm on the pad
    p = taxels(np.array([[0.0, 0.0, 0.0], [0.0, -0.0285, 0.0]]), np.array([1.0, 1.0]), SIZE, GRID, spread)
    assert p.sum() * TAXEL_AREA == pytest.approx(2.0 * 18.5 / 28.5, rel=0.02)
    # wholly off the pad, or no force: nothing
    assert not taxels(rect(0.009, 0.02, 0.0, 0.01), np.ones(4), SIZE, GRID, spread).any()
    assert not taxels(np.array([[0.02, 0.0, 0.0]]), np.array([5.0]), SIZE, GRID, spread).any()
    assert not taxels(FACE, np.zeros(4), SIZE, GRID, spread).any()


def test_a_point_contact_is_unchanged():
    """One point: the whole force on the taxel under it, or with the blur a Gaussian
    integrated over the taxels, as before the patches (at the pad's centre, where hardly
    any of it folds back at the edges: 4 sigma across the pad)."""
    x, y = -SX / 2 + 1.5 * SX / NX, -SY / 2 + 3.5 * SY / NY  # centre of taxel (1, 3)
    p = taxels(np.array([[x, y, 0.0]]), np.array([2.0]), SIZE, GRID, 0.0)
    assert p[3 * NX + 1] == pytest.approx(2.0 / TAXEL_AREA) and np.count_nonzero(p) == 1
    pc = taxels(np.array([[0.0, 0.0, 0.0]]), np.array([2.0]), SIZE, GRID, SPREAD)
    wx = np.diff(norm.cdf(np.linspace(-SX / 2, SX / 2, NX + 1), 0.0, SPREAD))
    wy = np.diff(norm.cdf(np.linspace(-SY / 2, SY / 2, NY + 1), 0.0, SPREAD))
    want = np.outer(wy, wx).reshape(-1) * 2.0 / (wx.sum() * wy.sum()) / TAXEL_AREA
    assert pc == pytest.approx(want, rel=2e-3, abs=1e-4 * want.max())


def test_tactile_costs_little_per_sample():
    """Baxter.tactile on a recorded pad (faces, lines, points): the microseconds per
    pad-sample are printed; the bound is generous (shared CPUs), the budget ~50 us."""
    import time

    robot = Baxter()
    kinds = [(FACE, FACE_F), (FACE[:3], FACE_F[:3]), (np.array([[0.0, -0.01, 0.0], [0.0, 0.01, 0.0]]), np.ones(2)),
             (np.array([[0.001, 0.002, 0.0]]), np.ones(1)), (np.zeros((0, 3)), np.zeros(0))]
    contacts = [kinds[i % len(kinds)] for i in range(2000)]
    t0 = time.perf_counter()
    out = robot.tactile(contacts, np.random.default_rng(0))
    us = (time.perf_counter() - t0) / len(contacts) * 1e6
    print(f"Baxter.tactile: {us:.1f} us per pad-sample")
    assert out.shape == (2000, NX * NY) and us < 1000.0


def test_the_trial_cache_key_follows_the_robots_signal_version():
    """Trials of any task on a Baxter cached before the pad model changed are not reused
    (its `version` is in the key); a robot of version 0 keeps its old keys."""
    from framework import registry
    from framework.experiment import sim_config

    task, backend = registry.get("task", "peg")(), registry.get("backend", "pybullet")()
    baxter, franka = registry.get("robot", "baxter")(), registry.get("robot", "franka")()
    for obj, name in ((task, "peg"), (backend, "pybullet"), (baxter, "baxter"), (franka, "franka")):
        obj.plugin_name = name
    assert sim_config(task, baxter, backend)["robot_version"] == 1
    assert "robot_version" not in sim_config(task, franka, backend)
