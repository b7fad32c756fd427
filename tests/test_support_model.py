"""The layer-based support model (energies.support) on analytic shapes, against
its polygon-exact reference (energies.support_reference) and against PrusaSlicer."""

from __future__ import annotations

import numpy as np
import pytest

from supportless.energies.support import SupportEnergy
from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from supportless.framework.geometry.solid import Solid
from solids import box_union, make_context


def rest_batch(solid: Solid):
    context = make_context(solid, [solid.vertices.mean(axis=0)], weights=np.ones((len(solid.vertices), 1)))
    return context, DeformationBatch(context, np.zeros(context.rig.num_parameters))


def model_volume(solid: Solid, **params) -> float:
    """Support volume in the solid's own unit (columns only unless asked)."""
    context, batch = rest_batch(solid)
    params = {"normalize": False, "interface_mm": 0.0, "outline_mm": 0.0, **params}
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
    # With bridges supported: PrusaSlicer 2.5 bridges a cap that rests on its
    # stem (see the next tests).
    solid = tee(30.0, 20.0)
    expected = (30.0 * 30.0 - 10.0 * 10.0) * 20.0
    assert model_volume(solid, resolution=resolution, bridges=False) == pytest.approx(expected, rel=0.03)


def test_a_slab_between_pillars_is_a_bridge_unless_bridges_are_supported():
    solid, span = slab_on_pillars()
    assert model_volume(solid, bridges=True) == 0.0
    assert model_volume(solid, bridges=False) == pytest.approx(span, rel=0.03)


def test_a_tee_cap_rests_on_its_stem_so_only_bands_along_its_edges_are_supported():
    # PrusaSlicer 2.5's BridgeDetector finds lines along the stem's edges with
    # both ends on the stem, so the cap is a bridge; its perimeters and 1.5 mm
    # along the two edges that cross the bridge stay supported.
    solid = tee(30.0, 20.0)
    bridged = model_volume(solid, bridges=True, size_mm=30.0)
    assert 0.1 * 16000.0 < bridged < 0.35 * 16000.0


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
    assert model_volume(solid, bridges=False) == pytest.approx(800.0 * 15.0, rel=0.03)


def test_the_interface_adds_its_height_per_supported_area():
    solid = tee(30.0, 20.0)
    context, batch = rest_batch(solid)
    columns = SupportEnergy(context, normalize=False, interface_mm=0.0, outline_mm=0.0).columns(batch)[0]
    energy = SupportEnergy(context, normalize=False, interface_mm=6.0, outline_mm=0.0)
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


def test_in_2d_the_same_rules_give_areas():
    tee_2d = box_union([((-5, 0), (5, 20)), ((-15, 20), (15, 24))])
    assert model_volume(tee_2d, bridges=False) == pytest.approx(20.0 * 20.0, rel=0.02)
    slab_2d = box_union([((0, 0), (5, 10)), ((25, 0), (30, 10)), ((0, 10), (30, 13))])
    assert model_volume(slab_2d, bridges=True) == 0.0
    assert model_volume(slab_2d, bridges=False) == pytest.approx(20.0 * 10.0, rel=0.02)
    assert model_volume(box_union([((0, 0), (10, 10))])) == 0.0


@pytest.mark.parametrize(
    "params",
    [{"threshold": 95.0}, {"resolution": 0}, {"softness": -1.0}, {"size_mm": 0.0}, {"interface_mm": -1.0}, {"bridge_slope": True}],
)
def test_bad_parameters_are_config_errors(params):
    context, _ = rest_batch(tee(30.0, 20.0))
    with pytest.raises(ConfigError):
        SupportEnergy(context, **params)


def test_the_reference_refuses_2d_shapes_with_a_clear_error():
    from supportless.energies.support_reference import reference_support

    square = box_union([((0, 0), (1, 1))])
    with pytest.raises(ConfigError, match="3D"):
        reference_support(square.vertices, square.boundary, (0.0, 1.0))


# ----------------------------------------------------------------------------- the polygon reference


def reference_volume(solid: Solid, **params) -> float:
    from supportless.energies.support_reference import reference_support

    return reference_support(solid.vertices, solid.boundary, **params).volume_mm3


def test_the_reference_gives_the_analytic_volumes():
    assert reference_volume(box_union([((0, 0, 0), (20, 20, 20))])) == 0.0
    assert reference_volume(tee(30.0, 20.0), bridges=False) == pytest.approx(800.0 * 20.0, rel=0.01)
    slab, span = slab_on_pillars()
    assert reference_volume(slab, bridges=False) == pytest.approx(span, rel=0.01)
    # Only the corners of the span, where the pillars' edges meet the slab's, stay supported.
    assert reference_volume(slab, bridges=True) < 0.01 * span
    shallow, wedge = leaning_wall(30.0)
    assert reference_volume(shallow) == pytest.approx(wedge, rel=0.03)
    assert reference_volume(leaning_wall(60.0)[0]) == 0.0


def cantilever() -> Solid:
    """A 12 x 12 x 40 column with a 32 long, 8 thick arm at its top."""
    return box_union([((0, -6, 0), (12, 6, 40)), ((12, -6, 32), (44, 6, 40))])


@pytest.mark.parametrize("bridges", [True, False])
@pytest.mark.parametrize("outline", [0.0, 2.0])
def test_the_fast_model_agrees_with_the_polygon_reference(bridges, outline):
    shapes = [tee(30.0, 20.0), tee(50.0, 8.0), slab_on_pillars()[0], leaning_wall(30.0)[0], leaning_wall(40.0)[0]]
    if not bridges:
        # With bridges on they differ on the cantilever: the reference's
        # BridgeDetector lines along the arm's one anchored edge count as
        # anchored, while PrusaSlicer 2.5.2 supports that arm in practice
        # (1408 mm of filament against 1463 mm with bridges supported), as
        # the fast model does (docs/bench/fidelity_single_turn.md).
        shapes.append(cantilever())
    # The grid's bands along bridge edges are a cell wide at least; without the
    # outline (which hides that in a larger volume) they differ by up to 25 %.
    tolerance = 0.12 if outline or not bridges else 0.25
    for solid in shapes:
        # The reference keeps PrusaSlicer's 1.5 mm along unsupported bridge
        # edges (SUPPORT_MATERIAL_MARGIN); the model's default adds the support
        # grid's rounding seen in the G-code, so it is compared at 1.5 mm.
        fast = model_volume(
            solid, bridges=bridges, outline_mm=outline, bridge_band_mm=1.5, size_mm=float(np.ptp(solid.vertices, axis=0).max())
        )
        exact = reference_volume(solid, bridges=bridges, outline_mm=outline)
        assert fast == pytest.approx(exact, rel=tolerance, abs=0.01 * 800.0 * 20.0)


def test_the_fast_model_agrees_with_the_reference_on_a_turned_tee():
    from supportless.framework.rigging.skinning import rotation_matrices

    solid = tee(30.0, 20.0)
    R = rotation_matrices(np.radians([20.0, 0.0, 0.0]), 3)  # the cap tilts 20 degrees: still an overhang
    turned = Solid(solid.vertices @ R.T, solid.elements, solid.boundary)
    fast = model_volume(turned, size_mm=float(np.ptp(turned.vertices, axis=0).max()))
    exact = reference_volume(turned)
    assert exact > 0
    assert fast == pytest.approx(exact, rel=0.05)


def test_a_slightly_tilted_cap_is_supported_like_the_reference():
    # Tilted by 3 degrees, each layer of the cap adds a band resting on the one
    # below; PrusaSlicer supports those bands (docs/bench/fidelity_single_turn.md), and the
    # model must not chain them into one bridged region.
    from supportless.framework.rigging.skinning import rotation_matrices

    solid = tee(30.0, 20.0)
    R = rotation_matrices(np.radians([3.0, 0.0, 0.0]), 3)
    turned = Solid(solid.vertices @ R.T, solid.elements, solid.boundary)
    size = float(np.ptp(turned.vertices, axis=0).max())
    shipped = {"outline_mm": 2.0, "interface_mm": 6.0}  # the defaults, which PrusaSlicer's figures fit
    bridged = model_volume(turned, size_mm=size, bridges=True, **shipped)  # its 3 mm bridge band matters not here
    # PrusaSlicer 2.5.2: 1944 mm of support filament with bridges on, 1913 mm off.
    assert bridged == pytest.approx(model_volume(turned, size_mm=size, bridges=False, **shipped), rel=0.05)
    # 8 %: the interface under each layer's grown contact band is counted per
    # cell here and per polygon there.
    assert bridged == pytest.approx(reference_volume(turned, bridges=True, **shipped), rel=0.08)


# ----------------------------------------------------------------------------- PrusaSlicer


@pytest.mark.slow
def test_the_model_agrees_with_prusaslicer_on_a_family_of_tees_after_one_calibration():
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes, slicer_available

    if not slicer_available():
        pytest.skip("PrusaSlicer is not installed (apt-get install prusa-slicer)")
    # PrusaSlicer 2.5 bridges part of a T's cap when dont_support_bridges is on,
    # which neither the model nor the reference reproduces (docs/bench/fidelity_single_turn.md):
    # the family is compared with bridges supported on both sides. Caps of
    # 40 mm and less get 10-40 % more filament than the model says (the
    # contact margin and the support's outline, not modelled; see
    # docs/bench/fidelity_single_turn.md), so the family starts at 50 mm.
    family = [tee(w, h) for w in (50.0, 60.0, 70.0) for h in (10.0, 25.0)]
    settings = SlicerSettings(extra=("--dont-support-bridges=0",))
    sliced = slice_meshes([(s.vertices, s.boundary) for s in family], (0, 0, 1), 45.0, settings=settings)
    assert all(r.ok for r in sliced), [r.message for r in sliced]
    scale = sliced[0].scale
    model = np.array([
        model_volume(s, bridges=False, interface_mm=6.0, outline_mm=2.0, size_mm=scale * float(np.ptp(s.vertices, axis=0).max())) * scale**3
        for s in family
    ])
    filament = np.array([r.support_mm for r in sliced])
    factor = np.median(filament / model)  # the one global calibration: mm of filament per mm^3
    np.testing.assert_array_less(np.abs(factor * model - filament) / filament, 0.10)


def _placed_tee(stem_height: float, tilt_deg: float) -> Solid:
    """A 30 mm T whose cap tilts by tilt_deg about x, standing on the plate."""
    from supportless.framework.rigging.skinning import rotation_matrices

    solid = tee(30.0, stem_height)
    V = solid.vertices @ rotation_matrices(np.radians([tilt_deg, 0.0, 0.0]), 3).T
    V[:, 2] -= V[:, 2].min()
    return Solid(V, solid.elements, solid.boundary)


def test_a_flat_cap_that_dips_through_a_slicing_plane_loses_part_of_its_bridge():
    # PrusaSlicer slices each 0.2 mm layer at its middle. A cap at 20.05 mm
    # tilted by 0.2 degrees spans 19.998-20.102 mm: the strip below the plane
    # at 20.1 shows one layer earlier, apart from the rest of the cap, and is
    # supported (PrusaSlicer 2.5.2: 1681 mm of filament against 1548 for the
    # flat cap; the polygon reference +18 %). The same tilt within one layer
    # (a cap at 20.0 mm: 19.948-20.052) changes nothing.
    shipped = {"outline_mm": 2.0, "interface_mm": 6.0}

    def both(solid):
        size = float(np.ptp(solid.vertices, axis=0).max())  # 1 mm per unit: the planes at (k + 1/2) 0.2
        return model_volume(solid, size_mm=size, **shipped), reference_volume(solid, **shipped)

    flat_model, flat_reference = both(_placed_tee(20.05, 0.0))
    within_model, within_reference = both(_placed_tee(20.0, 0.2))
    dipped_model, dipped_reference = both(_placed_tee(20.05, 0.2))
    assert within_model == pytest.approx(flat_model, rel=0.01)
    assert within_reference == pytest.approx(flat_reference, rel=0.01)
    assert dipped_reference > 1.1 * flat_reference
    assert dipped_model > 1.1 * flat_model
    # The model's 3 mm bridge band against the reference's 1.5 mm: the same shift on both.
    assert dipped_model / flat_model == pytest.approx(dipped_reference / flat_reference, rel=0.1)


def test_a_cap_on_a_slicing_plane_is_one_region_however_the_hits_round():
    # 20.1 mm is a slicing plane; the ray hits on the cap round to either side
    # of it. The cap stays one bridged region, as flat caps elsewhere.
    shipped = {"outline_mm": 2.0, "interface_mm": 6.0}
    on_plane = model_volume(_placed_tee(20.1, 0.0), size_mm=30.0, **shipped)
    off_plane = model_volume(_placed_tee(20.05, 0.0), size_mm=30.0, **shipped)
    assert on_plane == pytest.approx(off_plane, rel=0.02)


def test_the_default_scale_is_the_printers_print_size():
    from supportless.framework.problems.energy import DEFAULT_PRINT_SIZE_MM, EnergyContext, Printer

    solid = tee(30.0, 20.0)
    context, batch = rest_batch(solid)
    assert SupportEnergy(context).mm_per_unit == pytest.approx(DEFAULT_PRINT_SIZE_MM / 30.0)
    big = EnergyContext(context.rig, Printer((0.0, 0.0, 1.0), 45.0, size_mm=120.0))
    assert SupportEnergy(big).mm_per_unit == pytest.approx(120.0 / 30.0)
    assert SupportEnergy(big, size_mm=60.0).mm_per_unit == pytest.approx(2.0)


@pytest.mark.slow
def test_prusaslicer_supports_the_strip_of_a_cap_that_dips_through_a_slicing_plane(prusa_slicer):
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes

    flat, within, dipped = _placed_tee(20.05, 0.0), _placed_tee(20.0, 0.2), _placed_tee(20.05, 0.2)
    shapes = [flat, within, dipped]
    # The flat T sets the scale: 1 mm per unit, so the slicing planes are where the model puts them.
    size = float(np.ptp(flat.vertices, axis=0).max())
    sliced = slice_meshes([(s.vertices, s.boundary) for s in shapes], (0, 0, 1), 45.0, settings=SlicerSettings(size_mm=size), reference=0)
    assert all(r.ok for r in sliced), [r.message for r in sliced]
    assert sliced[0].scale == pytest.approx(1.0)
    filament = [r.support_mm for r in sliced]
    shipped = {"outline_mm": 2.0, "interface_mm": 6.0}
    model = [model_volume(s, size_mm=size, **shipped) for s in shapes]
    assert filament[1] == pytest.approx(filament[0], rel=0.02) and model[1] == pytest.approx(model[0], rel=0.02)
    assert filament[2] > 1.05 * filament[0] and model[2] > 1.05 * model[0]
