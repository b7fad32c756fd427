"""The schema of the Hydra app: structured-config dataclasses in a ConfigStore.

Every YAML file under ``experiments/conf`` is merged onto :class:`Config`, so
OmegaConf checks names (struct mode: a typo is an error) and types (``budget=abc``
is an error) while composing, before the app runs. Ranges and names that need
the registries (a weight below zero, ``alpha_max`` outside (0, 90), an unknown
energy or optimizer) are checked by :func:`experiments.validate.validate`, which also
runs before any work starts.

The schema is stored under the name ``supportless_schema``; ``config.yaml``
lists it first in its defaults list.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from supportless.experiments.measure.slicer import DEFAULT_TURNS
from supportless.experiments.joint import DEFAULT_CANDIDATES
from supportless.experiments.select import DEFAULT_FINALISTS
from supportless.framework.problems.limits import Limits
from supportless.framework.rigging.skinning import DEFAULT_MAX_ANGLE_DEG, DEFAULT_MAX_TRANSLATION
from supportless.framework.rigging.volume import VolumeOptions

SCHEMA_NAME = "supportless_schema"
_LIMIT_DEFAULTS = Limits()

# One source of truth for the proxy's defaults: the cache key depends on them.
_VOLUME_DEFAULTS = VolumeOptions()


@dataclass
class MeshConf:
    """What to deform.

    spec : ``builtin:NAME`` (``builtin:NAME2d`` in 2D) or a mesh file path.
    name : a short label for reports (defaults to the file's stem, or the
        built-in shape's name with "2d" for its 2D variant).
    path : only for ``mesh=file``; ``spec`` interpolates it (null there is an
        error reported by the app: a YAML ``???`` would not override the schema).
    """

    spec: Optional[str] = MISSING
    name: Optional[str] = None
    path: Optional[str] = None


class Pivot(str, enum.Enum):
    """Where the handles turn (framework.rigging.pivots.PIVOTS): each handle's centroid,
    or each bone's joint, the end nearer its skeleton's root; ``chain``: at the joint,
    and carried by the bone it hangs from (forward kinematics)."""

    centroid = "centroid"
    joint = "joint"
    chain = "chain"


@dataclass
class HandlesConf:
    """Where the skinning handles come from.

    source : ``default`` (the built-in shape's own handles; ``auto`` for files),
        ``auto`` (farthest-point sampling inside the solid), ``skeleton`` (bones
        along the solid's curve skeleton) or a .json/.tgf path.
    count : number of automatic handles (of bones for ``skeleton``).
    path : only for ``handles=file``; ``source`` interpolates it.
    pivot : where each handle turns: ``centroid`` (its point or midpoint),
        ``joint`` (a bone's end nearer its skeleton's root) or ``chain`` (at that
        joint, carried by the bone it hangs from; framework/rigging/pivots.py).
    """

    source: Optional[str] = "default"
    count: int = 10
    path: Optional[str] = None
    pivot: Pivot = Pivot.centroid


@dataclass
class TermConf:
    """One energy term: its weight, whether it is on, and its parameters.

    The term's key in ``energy.terms`` is its registered name (``arap``,
    ``overhang``, ``intersection`` or a plugin's).
    """

    weight: float = 1.0
    enabled: bool = True
    params: Dict[str, Any] = field(default_factory=dict)


@dataclass
class EnergyConf:
    """The objective: a weighted sum of registered terms."""

    label: Optional[str] = None
    terms: Dict[str, TermConf] = field(default_factory=dict)


@dataclass
class OptimizerConf:
    """A registered optimizer and its constructor options."""

    name: str = MISSING
    label: Optional[str] = None
    options: Dict[str, Any] = field(default_factory=dict)
    #: Independent searches sharing the budget, every one's optimum judged (optimizers/restarts.py).
    restarts: int = 1


@dataclass
class PrinterConf:
    """Build direction (null: +z in 3D, +y in 2D), the overhang angle in degrees,
    and the print size: the rest shape's largest extent in mm, the scale of
    the support model's layers and of the slicer judge (null: a file's own size,
    its units read as millimetres; DEFAULT_PRINT_SIZE_MM for a built-in shape)."""

    direction: Optional[List[float]] = None
    # null: the slicer profile's overhang threshold (90 - it), else DEFAULT_ALPHA_MAX
    alpha_max: Optional[float] = None
    size_mm: Optional[float] = None
    slicer_config: Optional[str] = None  # a PrusaSlicer .ini the judge and the slicer outcome load


@dataclass
class BoundsConf:
    """The search box: rotation angles within +-max_angle_deg, translations within
    +-max_translation times the bounding-box diagonal."""

    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG
    max_translation: float = DEFAULT_MAX_TRANSLATION


@dataclass
class LimitsConf:
    """The largest distortion a result may have (null switches a limit off); the
    defaults are framework.problems.limits.Limits's: Hausdorff after the best rigid
    alignment as a fraction of the diagonal, |volume change| as a fraction,
    the largest edge strain of the volume mesh, the ``strain_quantile``
    quantile of the surface's area-weighted edge strain, no inverted element,
    overlap as a fraction of the volume."""

    hausdorff: Optional[float] = _LIMIT_DEFAULTS.hausdorff
    volume: Optional[float] = _LIMIT_DEFAULTS.volume
    stretch: Optional[float] = _LIMIT_DEFAULTS.stretch
    strain: Optional[float] = _LIMIT_DEFAULTS.strain
    strain_quantile: float = _LIMIT_DEFAULTS.strain_quantile
    inverted: bool = _LIMIT_DEFAULTS.inverted
    overlap: Optional[float] = _LIMIT_DEFAULTS.overlap


@dataclass
class SelectConf:
    """The final judge: ``slicer_top_k`` candidates (and the rest pose) sliced by
    PrusaSlicer after the run, the least support returned; null: 4 when
    prusa-slicer is on PATH, else 0 (the optimum). ``archive``: how many
    distinct candidates the run keeps. The judge slices at ``printer.size_mm``."""

    slicer_top_k: Optional[int] = None
    archive: int = 16
    turns: int = DEFAULT_TURNS  # every slice figure: the mean over this many turns about the print direction
    finalists: int = DEFAULT_FINALISTS  # candidates sliced at every turn after the one-turn first pass


@dataclass
class OrientationConf:
    """The orientation search of the orient modes. ``candidates``: in orient_deform,
    the placements deformed and judged together, the shape as given and the best
    k - 1 distinct turns (1: deform only the orientation the slicer judged best
    alone, the sequential search; experiments/joint.py)."""

    candidates: int = DEFAULT_CANDIDATES


@dataclass
class VolumeConf:
    """fTetWild options; the defaults are :class:`framework.rigging.volume.VolumeOptions`'s own.

    path : a run folder (or the volume.npz in it) whose volume mesh is used
        instead of meshing again: with ``handles=file handles.path=RUN/handles.json``
        the run is repeated exactly (experiments/replay.py).
    """

    path: Optional[str] = None

    edge_length: float = _VOLUME_DEFAULTS.edge_length
    max_input_facets: int = _VOLUME_DEFAULTS.max_input_facets
    epsilon: float = _VOLUME_DEFAULTS.epsilon
    coarsen: bool = _VOLUME_DEFAULTS.coarsen
    optimize_iterations: int = _VOLUME_DEFAULTS.optimize_iterations
    stop_energy: float = _VOLUME_DEFAULTS.stop_energy
    max_elements: int = _VOLUME_DEFAULTS.max_elements  # larger volume meshes are refused before any meshing


@dataclass
class CacheConf:
    """The preprocessing cache; ``dir`` null means $SUPPORTLESS_CACHE_DIR or the user cache."""

    dir: Optional[str] = None
    enabled: bool = True


class Mode(str, enum.Enum):
    """What a run changes: deform the shape (the method), only turn it to its
    best orientation (the Tweaker-style baseline), or orient then deform."""

    deform = "deform"
    orient = "orient"
    orient_deform = "orient_deform"

    @property
    def orients(self) -> bool:
        """True when the mode searches an orientation first."""
        return self is not Mode.deform

    @property
    def deforms(self) -> bool:
        """True when the mode optimises a deformation."""
        return self is not Mode.orient


class Progress(str, enum.Enum):
    """How a run reports progress: a bar on a terminal and log lines otherwise (auto)."""

    auto = "auto"
    bar = "bar"
    log = "log"
    off = "off"


@dataclass
class OutputConf:
    """What each run writes besides result.json and history.jsonl."""

    meshes: bool = True
    renders: bool = True
    metrics: bool = True
    slicer: bool = False
    metrics_resolution: int = 256
    history_every: int = 1
    checkpoint_every: int = 10
    snapshot_seconds: float = 5.0
    progress: Progress = Progress.auto
    log_seconds: float = 5.0


@dataclass
class Config:
    """The whole configuration of one run."""

    mesh: MeshConf = field(default_factory=MeshConf)
    handles: HandlesConf = field(default_factory=HandlesConf)
    limits: LimitsConf = field(default_factory=LimitsConf)
    select: SelectConf = field(default_factory=SelectConf)
    energy: EnergyConf = field(default_factory=EnergyConf)
    optimizer: OptimizerConf = field(default_factory=OptimizerConf)
    printer: PrinterConf = field(default_factory=PrinterConf)
    bounds: BoundsConf = field(default_factory=BoundsConf)
    volume: VolumeConf = field(default_factory=VolumeConf)
    cache: CacheConf = field(default_factory=CacheConf)
    output: OutputConf = field(default_factory=OutputConf)
    orientation: OrientationConf = field(default_factory=OrientationConf)
    mode: Mode = Mode.orient_deform
    seed: int = 0
    budget: int = 6000
    max_seconds: Optional[float] = None
    resume: Optional[str] = None


def register_configs() -> None:
    """Store the schema (idempotent: storing the same node again replaces it)."""
    ConfigStore.instance().store(name=SCHEMA_NAME, node=Config)


register_configs()
