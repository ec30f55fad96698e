"""Positives where the suction cup fits: the outline of a top face, the face eroded by a margin, and
the trainer's positives drawn on it (`positive_margin`). Checked against shapely and analytic areas."""

from __future__ import annotations

import numpy as np
import pytest

shapely = pytest.importorskip("shapely")
from shapely.geometry import Polygon  # noqa: E402

from graspnerf_cli.common.faces import clearance, face_centre, face_outline  # noqa: E402
from graspnerf_cli.sim.catalog import CATALOG  # noqa: E402
from graspnerf_cli.training.candidates import sample_candidates, sample_on_faces, sample_positive  # noqa: E402

R = 0.0075  # execute's cup radius (GripperConfig.cup_radius)
LOW, HIGH = np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12])


def _quad(x0, y0, x1, y1, z=0.03):
    return [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]


def _placed(rects, yaw: float, at=(0.5, 0.05), z=0.04, dtype=np.float64) -> np.ndarray:
    """An object's rectangles (x0, y0, x1, y1) turned by yaw and moved to ``at``: quads (F, 4, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    quads = []
    for x0, y0, x1, y1 in rects:
        xy = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) @ rot.T + np.asarray(at)
        quads.append(np.c_[xy, np.full(4, z)])
    return np.asarray(quads).astype(dtype).astype(np.float64)


def _union(quads: np.ndarray, grid: float | None = None):
    return shapely.union_all([Polygon(q[:, :2]) for q in quads], grid_size=grid)


def _signed_distance(poly, pts: np.ndarray) -> np.ndarray:
    """shapely's signed distance from pts (N, 2) to the polygon's boundary: + inside."""
    dist = shapely.distance(poly.boundary, shapely.points(pts[:, :2]))
    return np.where(shapely.contains_xy(poly, pts[:, 0], pts[:, 1]), dist, -dist)


# the catalogue's L (6 x 6 cm, 2 cm wide): upright bar + foot, reflex corner at (-1, -1) cm
L_RECTS = [(-0.03, -0.03, -0.01, 0.03), (-0.01, -0.03, 0.03, -0.01)]
L_FACE = np.array([_quad(*r) for r in L_RECTS])
RECT_FACE = np.array([_quad(0.40, -0.02, 0.46, 0.02)])


@pytest.mark.parametrize("obj", CATALOG, ids=lambda o: o.name)
def test_clearance_matches_shapely_on_every_catalogue_face(obj):
    """The outline of the union (shared edges removed, T-junctions split) against shapely's union:
    exact in float64, and within shapely's snapping grid for corners stored in float32."""
    rng = np.random.default_rng(len(obj.rects))
    for dtype, grid, tol in ((np.float64, 1e-9, 2e-9), (np.float32, 1e-6, 1.5e-6)):
        quads = _placed(obj.rects, yaw=float(rng.uniform(0, 2 * np.pi)), dtype=dtype)
        poly = _union(quads, grid)
        assert poly.geom_type == "Polygon"
        pts = np.array([0.5, 0.05]) + rng.uniform(-0.05, 0.05, size=(4000, 2))
        np.testing.assert_allclose(clearance(pts, quads), _signed_distance(poly, pts), rtol=0, atol=tol)
        # the outline's length is the union's perimeter: nothing of a shared edge is left in it
        seg = face_outline(quads)
        assert np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum() == pytest.approx(poly.length, abs=10 * tol)


def test_eroded_rectangle_is_the_rectangle_shrunk_by_the_margin():
    """A 6 x 4 cm rectangle eroded by 7.5 mm: shapely's buffer(-r) is exact for a convex polygon."""
    eroded = _union(RECT_FACE).buffer(-R, join_style="mitre")
    assert eroded.area == pytest.approx((0.06 - 2 * R) * (0.04 - 2 * R), rel=1e-12)
    np.testing.assert_allclose(eroded.bounds, (0.40 + R, -0.02 + R, 0.46 - R, 0.02 - R), atol=1e-15)
    g = np.stack(np.meshgrid(np.linspace(0.39, 0.47, 161), np.linspace(-0.03, 0.03, 121)), -1).reshape(-1, 2)
    g = g + 1.234e-6  # off the grid lines, so no point is on the eroded boundary to rounding
    mine = clearance(g, RECT_FACE) >= R
    np.testing.assert_array_equal(mine, shapely.contains_xy(eroded, g[:, 0], g[:, 1]))
    pos = np.concatenate([sample_positive(RECT_FACE, np.random.default_rng(k), R) for k in range(3000)])
    assert shapely.contains_xy(eroded.buffer(1e-12), pos[:, 0], pos[:, 1]).all()
    np.testing.assert_allclose(pos[:, 2], 0.03)
    # uniform over the eroded rectangle: its centre, and its corners reached
    np.testing.assert_allclose(pos[:, :2].mean(0), (0.43, 0.0), atol=6e-4)
    np.testing.assert_allclose(pos[:, :2].min(0), (0.40 + R, -0.02 + R), atol=1.5e-3)
    np.testing.assert_allclose(pos[:, :2].max(0), (0.46 - R, 0.02 - R), atol=1.5e-3)


def test_eroded_l_is_exact_against_shapely_and_the_analytic_area():
    """The L eroded by r: the two arms shrunk by r (shapely's mitre buffer, exact: 4.25 cm^2) plus, at the
    reflex corner, the r x r square outside the quarter disc around it, (1 - pi/4) r^2. Shapely's round
    buffer approximates that arc by chords; the exact set agrees with it off a band of the chord error."""
    poly = _union(L_FACE)
    mitre = poly.buffer(-R, join_style="mitre")
    assert mitre.area == pytest.approx(4.25e-4, rel=1e-12)
    exact_area = 4.25e-4 + (1 - np.pi / 4) * R**2
    round_ = poly.buffer(-R, quad_segs=512)
    chord = R * (1 - np.cos(np.pi / 1024))  # the arc's chords cut at most this far in
    assert round_.area == pytest.approx(exact_area, abs=chord * round_.length)
    g = np.stack(np.meshgrid(np.linspace(-0.031, 0.031, 311), np.linspace(-0.031, 0.031, 311)), -1).reshape(-1, 2)
    g = g + 1.234e-6
    mine = clearance(g, L_FACE) >= R
    ref = shapely.contains_xy(round_, g[:, 0], g[:, 1])
    off_band = shapely.distance(round_.boundary, shapely.points(g)) > 2 * chord
    np.testing.assert_array_equal(mine[off_band], ref[off_band])
    np.testing.assert_allclose(clearance(g, L_FACE), _signed_distance(poly, g), rtol=0, atol=1e-15)
    # the corner piece is in the eroded face, the reflex corner's disc is not
    corner = np.array([[-0.0175 + 1e-4, -0.0175 + 1e-4], [-0.01 - R / 2, -0.01 - R / 2]])
    assert (clearance(corner, L_FACE) >= R).tolist() == [True, False]
    # positives: uniform over the exact eroded L (the corner piece gets its share of the area)
    pos = np.concatenate([sample_positive(L_FACE, np.random.default_rng(k), R) for k in range(4000)])
    assert (clearance(pos, L_FACE) >= R).all()
    in_piece = (pos[:, 0] > -0.0175) & (pos[:, 1] > -0.0175)
    assert in_piece.mean() == pytest.approx((1 - np.pi / 4) * R**2 / exact_area, abs=0.01)
    np.testing.assert_allclose(pos[:, :2].mean(0), np.asarray(round_.centroid.coords[0]), atol=6e-4)


def test_margin_zero_draws_the_papers_positive():
    for k in range(5):
        plain = sample_candidates(L_FACE, LOW, HIGH, 64, np.random.default_rng(k))
        zero = sample_candidates(L_FACE, LOW, HIGH, 64, np.random.default_rng(k), positive_margin=0.0)
        np.testing.assert_array_equal(plain, zero)
        np.testing.assert_array_equal(plain[:1], sample_on_faces(L_FACE, 1, np.random.default_rng(k)))
    eroded = sample_candidates(L_FACE, LOW, HIGH, 64, np.random.default_rng(0), positive_margin=R)
    assert clearance(eroded[:1], L_FACE)[0] >= R


def test_a_face_too_small_for_the_cup_keeps_its_centre():
    strip = np.array([_quad(0.40, 0.00, 0.41, 0.04)])  # 1 cm wide: a 7.5 mm cup cannot fit
    pos = sample_positive(strip, np.random.default_rng(0), R)
    np.testing.assert_allclose(pos, [[0.405, 0.02, 0.03]], atol=1e-15)
    # a U whose area centroid lies in its notch: the centre chosen is a quad's, on the face
    u = np.array([_quad(0.0, 0.0, 0.01, 0.04), _quad(0.01, 0.0, 0.03, 0.01), _quad(0.03, 0.0, 0.04, 0.04)])
    centre = face_centre(u)
    assert clearance(centre[None], u)[0] == pytest.approx(0.005)
    np.testing.assert_allclose(sample_positive(u, np.random.default_rng(0), 0.006), centre[None])


def test_positive_margin_config_is_fingerprint_neutral_and_validated():
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.presets import resolve

    plain = resolve("transfer", "cpu")
    assert plain.positive_margin == 0.0 and "positive_margin" not in plain.fingerprint_dump()
    on = resolve("transfer", "cpu", overrides=[f"positive_margin={R}"])
    assert on.fingerprint_dump()["positive_margin"] == R
    assert {k: v for k, v in on.fingerprint_dump().items() if k != "positive_margin"} == plain.fingerprint_dump()
    with pytest.raises(UsageError, match="positive_margin"):
        resolve("transfer", "cpu", overrides=["positive_margin=-0.001"])


def test_trainer_draws_its_positives_on_the_eroded_face(multi_dataset, tmp_path):
    from graspnerf_cli.presets import resolve
    from graspnerf_cli.training.transfer import TransferRequest
    from graspnerf_cli.training.transfer_trainer import TransferTrainer

    cfg = resolve("transfer", "smoke", overrides=["joint_model.vit_name=none", f"positive_margin={R}"])
    tr = TransferTrainer(
        TransferRequest(data=str(multi_dataset.path), backbone=None, config=cfg, out=tmp_path / "m", plain=True)
    )
    obs = np.arange(tr.train.observations)
    _, _, _, x, _ = tr.batch(tr.train, None, obs, lambda k: np.random.default_rng([7, k]))
    scenes, _ = tr.train.split(obs)
    margins = [clearance(x[k, :1].double().numpy(), tr.train.faces[s])[0] for k, s in enumerate(scenes)]
    assert min(margins) >= R - 1e-6  # x is float32
