"""The layer-based support model (energies.support) on analytic shapes, against
its polygon-exact reference (energies.support_reference) and against PrusaSlicer."""

from __future__ import annotations

import numpy as np
import pytest

from supportless.energies.support import SupportEnergy
from supportless.framework.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from supportless.framework.solid import Solid
from solids import box_union, make_context


def rest_batch(solid: Solid):
    context = make_context(solid, [solid.vertices.mean(axis=0)], weights=np.ones((len(solid.vertices), 1)))
    return context, DeformationBatch(context, np.zeros(context.rig.num_parameters))


def model_volume(solid: Solid, **params) -> float:
    """Support volume in the solid's own unit (columns only unless asked)."""
    context, batch = rest_batch(solid)
    params = {"normalize": False, "interface_mm": 0.0, **params}
    return float(SupportEnergy(context, **params)(batch)[0])


def tee(width: float, stem_height: float, cap: float = 4.0, stem: float = 10.0) -> Solid:
    """A T: a stem x stem column of height stem_height under a width x width cap."""
    half, s = 0.5 * width, 0.5 * stem
    return box_union([((-s, -s, 0), (s, s, stem_height)), ((-half, -half, stem_height), (half, half, stem_height + cap))])


def slab_on_pillars() -> tuple[Solid, float]:
    """A 30 x 10 x 3 slab on two 5 x 10 x 10 pillars; the span under it is 20 x 10 x 10."""
    solid = box_union([((0, 0, 0), (5, 10, 10)), ((25, 0, 0), (30, 10, 10)), ((0, 0, 10), (30, 10, 13))])
    return solid, 20.0 * 10.0 * 10.0


def leaning_wall(slope_deg: float, height: float = 10.0) -> tuple[Solid, float]:
    """A 10 x 10 x height block sheared so that its -x face leans at slope_deg
    from the horizontal; the wedge of air under that face has volume
    0.5 * height * (height / tan(slope)) * 10."""
    solid = box_union([((0, 0, 0), (10, 10, height))], refine=1.0)
    run = 1.0 / np.tan(np.radians(slope_deg))
    V = solid.vertices.copy()
    V[:, 0] += V[:, 2] * run  # a shear: volumes keep their sign
    return Solid(V, solid.elements, solid.boundary), 0.5 * height * height * run * 10.0


# ----------------------------------------------------------------------------- analytic shapes


def test_a_cube_on_the_plate_needs_no_support():
    assert model_volume(box_union([((0, 0, 0), (20, 20, 20))])) == 0.0


@pytest.mark.parametrize("resolution", [32, 64])
def test_a_tee_cap_gives_the_volume_under_it(resolution):
    solid = tee(30.0, 20.0)
    expected = (30.0 * 30.0 - 10.0 * 10.0) * 20.0
    assert model_volume(solid, resolution=resolution) == pytest.approx(expected, rel=0.03)


def test_a_slab_between_pillars_is_a_bridge_unless_bridges_are_supported():
    solid, span = slab_on_pillars()
    assert model_volume(solid, bridges=True) == 0.0
    assert model_volume(solid, bridges=False) == pytest.approx(span, rel=0.03)


def test_a_tee_cap_is_no_bridge():
    # Every line across the cap ends in the air on one side of the stem.
    solid = tee(30.0, 20.0)
    assert model_volume(solid, bridges=True) == pytest.approx(model_volume(solid, bridges=False), rel=1e-12)


def test_a_wall_at_30_degrees_is_supported_and_one_at_60_is_not():
    shallow, wedge = leaning_wall(30.0)
    steep, _ = leaning_wall(60.0)
    assert model_volume(shallow, threshold=45.0) == pytest.approx(wedge, rel=0.05)
    assert model_volume(steep, threshold=45.0) == 0.0


def test_the_threshold_is_inclusive_by_one_degree_as_in_prusaslicer():
    # PrusaSlicer supports slopes below threshold + 1 degree.
    wall, wedge = leaning_wall(45.5)
    assert model_volume(wall, threshold=45.0) == pytest.approx(wedge, rel=0.05)
    assert model_volume(wall, threshold=44.0) == 0.0


def test_support_stops_on_the_model_below():
    # A cap over a lower ledge: the columns end on the ledge, not the plate.
    solid = box_union([((-5, -5, 0), (5, 5, 20)), ((-15, -15, 0), (15, 15, 5)), ((-15, -15, 20), (15, 15, 24))])
    assert model_volume(solid) == pytest.approx(800.0 * 15.0, rel=0.03)


def test_the_interface_adds_its_height_per_supported_area():
    solid = tee(30.0, 20.0)
    context, batch = rest_batch(solid)
    columns = SupportEnergy(context, normalize=False, interface_mm=0.0).columns(batch)[0]
    energy = SupportEnergy(context, normalize=False, interface_mm=6.0)
    with_interface = energy.columns(batch)[0]
    assert with_interface[0] - columns[0] == pytest.approx(columns[1] * 6.0 / energy.mm_per_unit, rel=1e-9)


def test_the_smooth_surrogate_is_continuous_in_the_slope():
    values = [model_volume(leaning_wall(s)[0], softness=6.0) for s in (44.0, 45.5, 47.0, 50.0)]
    assert values[0] > values[1] > values[2] > values[3] == 0.0


def test_a_batch_gives_one_value_per_shape_independently():
    solid = tee(30.0, 20.0)
    context, _ = rest_batch(solid)
    rng = np.random.default_rng(1)
    X = rng.normal(scale=0.05, size=(3, context.rig.num_parameters))
    energy = SupportEnergy(context)
    together = energy(DeformationBatch(context, X))
    alone = [energy(DeformationBatch(context, x[None]))[0] for x in X]
    assert together.shape == (3,)
    np.testing.assert_allclose(together, alone, rtol=1e-12)


@pytest.mark.parametrize(
    "params",
    [{"threshold": 95.0}, {"resolution": 0}, {"softness": -1.0}, {"size_mm": 0.0}, {"interface_mm": -1.0}, {"bridge_slope": True}],
)
def test_bad_parameters_are_config_errors(params):
    context, _ = rest_batch(tee(30.0, 20.0))
    with pytest.raises(ConfigError):
        SupportEnergy(context, **params)
