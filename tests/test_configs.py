"""Every config and preset of the Hydra app composes and validates; bad configs fail early.

Composition uses Hydra's compose API (no run). The bad-config cases go
through the real command line in-process, with the geometry pipeline
replaced by a function that fails the test: each must exit with status 2 and
one line, before any tetrahedralization.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.core.override_parser.overrides_parser import OverridesParser

import supportless.experiments.schema  # noqa: F401  (stores the schema)
from supportless.experiments import cli
from supportless.experiments.validate import validate
from supportless.framework.errors import ConfigError

CONF = Path(__file__).resolve().parents[1] / "experiments" / "conf"
GROUPS = ("mesh", "handles", "energy", "optimizer", "printer")


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.fixture
def required_files(tmp_path) -> dict[str, str]:
    """Files that mesh=file and handles=file point at (validation checks that they exist)."""
    mesh = tmp_path / "part.stl"
    mesh.write_bytes(b"\0" * 84)
    handles = tmp_path / "rig.json"
    handles.write_text(json.dumps({"handles": [{"point": [0, 0, 0]}]}))
    return {"mesh": f"mesh.path={mesh}", "handles": f"handles.path={handles}"}


def compose_app(overrides: list[str], hydra: bool = False):
    with initialize_config_module("supportless.experiments.conf", version_base="1.3"):
        return compose("config", overrides=overrides, return_hydra_config=hydra)


def test_groups_have_the_documented_options():
    from supportless.framework.meshes.shapes import builtin_names

    meshes = set(options("mesh"))
    assert {*builtin_names(), *(n + "2d" for n in builtin_names()), "file"} <= meshes
    assert {"default", "auto", "file"} <= set(options("handles"))
    assert {"default", "no_arap", "no_overhang", "no_intersection"} <= set(options("energy"))
    assert {"pso", "bobyqa", "cobyla", "neldermead", "sbplx", "direct_l", "crs2_lm", "isres", "mlsl"} <= set(options("optimizer"))
    assert {"default", "y_up"} <= set(options("printer"))
    assert {"ablation_terms", "optimizers", "alpha_sweep", "weights"} <= set(options("experiment"))


@pytest.mark.parametrize("group,name", [(g, n) for g in GROUPS for n in options(g)])
def test_every_group_option_composes_and_validates(group, name, required_files):
    extra = [required_files[group]] if name == "file" and group in required_files else []
    cfg = compose_app([f"{group}={name}", *extra])
    settings = validate(cfg)
    if group == "mesh" and name != "file":
        assert settings.mesh_spec == f"builtin:{name}"
    if group == "optimizer":
        assert settings.optimizer.registry_name == cfg.optimizer.name
        assert settings.optimizer_label == name
    if group == "energy" and name.startswith("no_"):
        dropped = name[len("no_"):]
        assert dropped not in [t.name for t in settings.terms]
        assert len(settings.terms) == 2


def test_nlopt_configs_name_their_algorithm():
    from supportless.optimizers import NLOPT_ALGORITHMS

    expected = {
        "bobyqa": "LN_BOBYQA", "cobyla": "LN_COBYLA", "neldermead": "LN_NELDERMEAD", "sbplx": "LN_SBPLX",
        "direct_l": "GN_DIRECT_L", "crs2_lm": "GN_CRS2_LM", "isres": "GN_ISRES", "mlsl": "G_MLSL_LDS",
    }
    for name, algorithm in expected.items():
        cfg = compose_app([f"optimizer={name}"])
        assert cfg.optimizer.name == "nlopt"
        assert cfg.optimizer.options.algorithm == algorithm
        assert algorithm in NLOPT_ALGORITHMS


def test_default_config_is_the_make_run_config():
    cfg = compose_app([])
    settings = validate(cfg)
    assert settings.mesh_spec.startswith("builtin:")
    assert [t.name for t in settings.terms] == ["arap", "overhang", "intersection"]
    assert settings.optimizer.registry_name == "pso"
    assert settings.termination.max_evaluations == cfg.budget == 6000


@pytest.mark.parametrize("launcher,target", [
    ("joblib", "JoblibLauncher"),
    ("slurm", "SlurmLauncher"),
    ("local", "LocalLauncher"),
    ("submitit_local", "LocalLauncher"),
])
def test_launchers_compose(launcher, target):
    cfg = compose_app([f"hydra/launcher={launcher}"], hydra=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    if launcher == "slurm":
        launcher_cfg = cfg.hydra.launcher
        assert launcher_cfg.timeout_min == 60 and launcher_cfg.cpus_per_task == 2
        assert "partition" in launcher_cfg and launcher_cfg.partition is None


def sweep_values(key: str, value: str) -> list[str]:
    override = OverridesParser.create().parse_override(f"{key}={value}")
    return list(override.sweep_string_iterator()) if override.is_sweep_override() else [str(override.value())]


#: Presets for one run (``supportless run +experiment=NAME``), not sweeps.
SINGLE_RUN_PRESETS = ("pose",)


@pytest.mark.parametrize("preset", [p for p in options("experiment") if p not in SINGLE_RUN_PRESETS])
def test_every_preset_composes_and_each_sweep_value_validates(preset):
    cfg = compose_app([f"+experiment={preset}"], hydra=True)
    params = cfg.hydra.sweeper.params
    assert params, f"preset {preset} sweeps nothing"
    assert "seed" in params, "presets repeat over seeds, so a report can show the spread"
    for key, value in params.items():
        values = sweep_values(key, str(value))
        assert len(values) >= 2, f"{preset}: {key} takes a single value"
        for v in values:
            validate(compose_app([f"+experiment={preset}", f"{key}={v}"]))


def test_single_run_presets_compose_validate_and_sweep_nothing():
    for preset in SINGLE_RUN_PRESETS:
        cfg = compose_app([f"+experiment={preset}"], hydra=True)
        assert not cfg.hydra.sweeper.params, f"{preset} is a single-run preset"
        validate(compose_app([f"+experiment={preset}"]))


def test_pose_preset_bounds_what_a_person_sees_and_keeps_the_defaults_elsewhere():
    pose = compose_app(["+experiment=pose"])
    default = compose_app([])
    assert pose.handles.source == "skeleton" and pose.handles.pivot == "chain"
    assert (pose.bounds.max_angle_deg, pose.bounds.max_translation) == (45.0, 0.2)
    assert pose.limits.hausdorff is None and pose.limits.stretch is None
    assert pose.limits.strain == 0.2 and pose.limits.strain_quantile == 0.99
    assert pose.limits.volume == 0.01 and pose.limits.inverted is True and pose.limits.overlap == 1e-6
    # Keeping the shape stays the default: the preset changes nothing unless asked for.
    assert default.handles.source == "default" and default.handles.pivot == "centroid"
    assert default.limits.hausdorff == 0.05 and default.limits.stretch == 0.1 and default.limits.strain is None
    # The preset works on any mesh: a file given first keeps it.
    assert compose_app(["mesh=arch", "+experiment=pose"]).mesh.spec == "builtin:arch"


def test_ablation_drops_every_default_term_in_turn():
    cfg = compose_app(["+experiment=ablation_terms"], hydra=True)
    energies = sweep_values("energy", cfg.hydra.sweeper.params.energy)
    terms = list(compose_app([]).energy.terms)
    assert sorted(energies) == sorted(["default", *(f"no_{t}" for t in terms)])


def test_optimizers_preset_covers_every_optimizer_config_at_one_budget():
    cfg = compose_app(["+experiment=optimizers"], hydra=True)
    assert sorted(sweep_values("optimizer", cfg.hydra.sweeper.params.optimizer)) == options("optimizer")
    assert "budget" not in cfg.hydra.sweeper.params  # the same budget for every optimizer
    assert len(sweep_values("seed", cfg.hydra.sweeper.params.seed)) >= 3


def test_alpha_sweep_spans_30_to_60_degrees():
    cfg = compose_app(["+experiment=alpha_sweep"], hydra=True)
    angles = [float(v) for v in sweep_values("printer.alpha_max", cfg.hydra.sweeper.params["printer.alpha_max"])]
    assert min(angles) == 30 and max(angles) == 60


# --------------------------------------------------------------------------- bad configs


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if the app gets as far as preparing the geometry."""
    import supportless.framework.problems.pipeline
    import supportless.framework.rigging.volume

    def forbidden(*args, **kwargs):
        raise AssertionError("the geometry pipeline ran although the config is invalid")

    monkeypatch.setattr(supportless.framework.problems.pipeline, "prepare", forbidden)
    monkeypatch.setattr(supportless.framework.rigging.volume, "tetrahedralize", forbidden)


@pytest.fixture
def bogus_energy_dir(tmp_path) -> Path:
    """A user's config folder with a misspelt energy name in an energy YAML."""
    folder = tmp_path / "user_conf" / "energy"
    folder.mkdir(parents=True)
    (folder / "typo.yaml").write_text("defaults:\n  - default\n  - _self_\nterms:\n  overhangg:\n    weight: 1.0\n")
    return folder.parent


BAD_CONFIGS = [
    (["budgett=3"], "budgett"),
    (["+budgett=3"], "unknown config key(s) budgett"),
    (["+printer.angle=30"], "unknown config key(s) printer.angle"),
    (["budget=abc"], "budget"),
    (["budget=0"], "budget = 0"),
    (["budget=-5"], "budget = -5"),
    (["energy.terms.arap.weight=-1"], "energy.terms.arap.weight = -1"),
    (["printer.alpha_max=95"], "printer.alpha_max = 95 is outside (0, 90)"),
    (["printer.alpha_max=0"], "printer.alpha_max = 0 is outside (0, 90)"),
    (["printer.direction=[0,0,0]"], "print direction"),
    (["printer.size_mm=0"], "printer.size_mm = 0"),
    (["+select.size_mm=50"], "unknown config key(s) select.size_mm"),
    (["optimizer.name=foo"], "unknown optimizer 'foo'; known optimizers: "),
    (["optimizer=nope"], "optimizer/nope"),
    (["optimizer.options.swarm_siz=3"], "swarm_siz"),
    (["optimizer=bobyqa", "optimizer.options.algorithm=LN_FOO"], "unknown nlopt algorithm 'LN_FOO'"),
    (["energy.terms.arap.params.clusterz=3"], "clusterz"),
    (["energy.terms.overhang.params.variant=bogus"], "unknown overhang variant 'bogus'"),
    (["mesh=file"], "mesh.path is not set"),
    (["mesh=file", "mesh.path=/nonexistent/part.stl"], "does not exist"),
    (["mesh.spec=builtin:blob"], "unknown built-in shape"),
    (["printer.direction=[0,1]"], "has 2 components but builtin:mushroom is 3D"),
    (["mesh=cantilever2d", "printer=y_up"], "has 3 components but builtin:cantilever2d is 2D"),
    (["handles=auto", "handles.count=0"], "handles.count = 0"),
    (["handles.pivot=elbow"], "use one of centroid, joint"),
    (["limits.strain_quantile=1.5"], "limits.strain_quantile = 1.5 is outside (0, 1]"),
    (["limits.strain_quantile=0"], "limits.strain_quantile = 0 is outside (0, 1]"),
    (["limits.strain=0"], "limits.strain = 0 is outside (0, inf)"),
    (["seed=-1"], "seed = -1"),
    (["bounds.max_angle_deg=-3"], "bounds.max_angle_deg = -3"),
    (["volume.edge_length=2"], "edge_length"),
    (["resume=/nonexistent/checkpoint.pkl"], "does not exist"),
]


@pytest.mark.parametrize("overrides,message", BAD_CONFIGS, ids=[" ".join(o) for o, _ in BAD_CONFIGS])
def test_bad_config_fails_with_one_line_before_any_work(overrides, message, tmp_path, capsys, no_work):
    status = cli.main(["run", *overrides, f"hydra.run.dir={tmp_path / 'run'}", "output.progress=off"])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ")
    assert message in lines[0]
    assert "Traceback" not in captured.err + captured.out


def test_corrupt_checkpoint_fails_before_any_work(tmp_path, capsys, no_work):
    checkpoint = tmp_path / "checkpoint.pkl"
    checkpoint.write_bytes(b"\x80\x05not a pickle")
    status = cli.main(["run", f"resume={tmp_path}", f"hydra.run.dir={tmp_path / 'run'}"])
    line = capsys.readouterr().err.strip()
    assert status == 2 and line.startswith(f"error: resume checkpoint {checkpoint} is not readable")


def test_a_file_mesh_with_a_direction_of_the_wrong_size_fails_before_any_work(tmp_path, capsys, no_work):
    import trimesh

    part = tmp_path / "cube.stl"
    trimesh.creation.box((10.0, 10.0, 10.0)).export(part)  # 3D
    status = cli.main(["run", "mesh=file", f"mesh.path={part}", "printer.direction=[0,1]", f"hydra.run.dir={tmp_path / 'run'}"])
    line = capsys.readouterr().err.strip()
    assert status == 2 and line.startswith("error: printer.direction [0.0, 1.0] has 2 components but") and "cube.stl is 3D" in line


def test_unsupported_mesh_format_fails_before_reading(tmp_path, capsys, no_work):
    part = tmp_path / "part.step"
    part.write_text("ISO-10303-21;")
    status = cli.main(["run", "mesh=file", f"mesh.path={part}", f"hydra.run.dir={tmp_path / 'run'}"])
    line = capsys.readouterr().err.strip()
    assert status == 2 and line.startswith("error: unsupported mesh format '.step'") and ".stl" in line


def test_unknown_energy_name_lists_the_known_ones(tmp_path, capsys, no_work, bogus_energy_dir):
    status = cli.main(["run", f"hydra.searchpath=[file://{bogus_energy_dir}]", "energy=typo", f"hydra.run.dir={tmp_path / 'run'}"])
    line = capsys.readouterr().err.strip()
    assert status == 2
    assert line.startswith("error: unknown energy 'overhangg'")
    for known in ("arap", "intersection", "overhang"):
        assert known in line
    # The failed run says why in its own folder, for reports.
    error = json.loads((tmp_path / "run" / "error.json").read_text())
    assert error["status"] == "failed" and "overhangg" in error["error"]


def test_unknown_command_and_usage(capsys):
    assert cli.main(["frobnicate"]) == 2
    assert "unknown command" in capsys.readouterr().err
    assert cli.main(["--help"]) == 0
    assert "supportless run" in capsys.readouterr().out


@pytest.mark.parametrize("sweep,message", [
    (["budget=0", "seed=0,1,2"], "budget = 0"),
    (["+experiment=alpha_sweep", "energy.terms.arap.weight=-2"], "energy.terms.arap.weight = -2"),
    (["printer.alpha_max=95,45"], "printer.alpha_max = 95"),  # the first job's value
])
def test_a_sweep_checks_its_first_job_before_launching(sweep, message, tmp_path, capsys, no_work):
    status = cli.main(["run", "-m", *sweep, f"hydra.sweep.dir={tmp_path / 'sweep'}"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(lines) == 1
    assert message in lines[0] and "nothing was launched" in lines[0]
    assert not (tmp_path / "sweep" / "0").exists()


def test_slurm_launcher_without_slurm_says_so_in_one_line(tmp_path, capsys, no_work):
    import shutil

    if shutil.which("srun"):
        pytest.skip("this machine has SLURM; the launcher would submit jobs")
    status = cli.main(["run", "-m", "hydra/launcher=slurm", f"hydra.sweep.dir={tmp_path / 'sweep'}"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert lines[-1].startswith("error: the slurm launcher found no SLURM here") and "submitit_local" in lines[-1]


# --------------------------------------------------------------------------- one home per default
# The YAML files repeat some defaults so that a user sees (and can override) them;
# each has one home in the code, and these tests fail when the two drift apart.


def _plain(value):
    import enum

    return value.value if isinstance(value, enum.Enum) else value


def test_pso_yaml_lists_exactly_the_pso_option_defaults():
    import dataclasses

    from omegaconf import OmegaConf

    from supportless.optimizers.pso import PSOOptions

    listed = OmegaConf.to_container(compose_app(["optimizer=pso"]).optimizer.options)
    defaults = {f.name: _plain(f.default) for f in dataclasses.fields(PSOOptions)}
    assert listed == defaults
    # And the listed values build the default options (the YAML spells enums as their values).
    assert PSOOptions(**listed) == PSOOptions()


def test_default_energy_yaml_is_the_pipeline_default_energy():
    import inspect

    from supportless.framework.problems.pipeline import DEFAULT_TERMS
    from supportless.framework.registry import ENERGIES

    terms = compose_app([]).energy.terms
    assert list(terms) == [t.name for t in DEFAULT_TERMS]
    for spec in DEFAULT_TERMS:
        term = terms[spec.name]
        assert (term.weight, term.enabled) == (spec.weight, True), spec.name
        params = dict(term.params)
        assert set(spec.params) <= set(params), spec.name
        # A parameter the YAML lists but DEFAULT_TERMS leaves out must be the constructor's default.
        constructor = inspect.signature(ENERGIES.get(spec.name)).parameters
        expected = {key: spec.params.get(key, constructor[key].default) for key in params}
        assert params == expected, spec.name


def test_printer_and_bounds_defaults_have_one_home():
    import inspect

    from supportless.experiments.schema import BoundsConf, PrinterConf
    from supportless.framework.problems import pipeline
    from supportless.framework.problems.energy import DEFAULT_ALPHA_MAX, DEFAULT_PRINT_SIZE_MM, Printer
    from supportless.framework.rigging.skinning import DEFAULT_MAX_ANGLE_DEG, DEFAULT_MAX_TRANSLATION

    cfg = compose_app([])
    # null: the slicer profile's threshold when printer.slicer_config gives one, else the printer's default.
    assert cfg.printer.alpha_max is None and PrinterConf.alpha_max is None
    from supportless.experiments.validate import validate

    assert validate(cfg).alpha_max == Printer((0.0, 0.0, 1.0)).alpha_max == DEFAULT_ALPHA_MAX
    # One print size for the support model's layers and the slicer judge.
    # null: a file at its own size (known once it is read), a built-in shape at the printer's default.
    assert cfg.printer.size_mm is None and PrinterConf.size_mm is None
    assert validate(cfg).size_mm == Printer((0.0, 0.0, 1.0)).size_mm == DEFAULT_PRINT_SIZE_MM
    assert "size_mm" not in cfg.select and compose_app(["printer=y_up"]).printer.size_mm is None
    assert Printer.default(3).alpha_max == DEFAULT_ALPHA_MAX
    bounds = (DEFAULT_MAX_ANGLE_DEG, DEFAULT_MAX_TRANSLATION)
    assert (cfg.bounds.max_angle_deg, cfg.bounds.max_translation) == bounds
    assert (BoundsConf.max_angle_deg, BoundsConf.max_translation) == bounds
    signature = inspect.signature(pipeline.build_problem).parameters
    assert (signature["max_angle_deg"].default, signature["max_translation"].default) == bounds


def test_every_alpha_max_default_in_the_package_is_the_printers():
    """Functions taking an ``alpha_max`` (metrics, slicer, renders...) default to the one value."""
    import importlib
    import inspect
    import pkgutil

    from supportless.framework.problems.energy import DEFAULT_ALPHA_MAX

    seen = []
    for package in ("framework", "energies", "optimizers", "experiments"):
        root = importlib.import_module(f"supportless.{package}")
        for info in pkgutil.walk_packages(root.__path__, f"supportless.{package}."):
            if info.name.endswith(".__main__"):
                continue
            module = importlib.import_module(info.name)
            for owner in [module, *(v for v in vars(module).values() if inspect.isclass(v))]:
                for name, function in vars(owner).items():
                    if not callable(function) or getattr(function, "__module__", None) != info.name:
                        continue
                    try:
                        parameter = inspect.signature(function).parameters.get("alpha_max")
                    except (TypeError, ValueError):
                        continue
                    if parameter is not None and parameter.default not in (inspect.Parameter.empty, None):
                        seen.append((f"{info.name}.{name}", parameter.default))
    assert seen, "no function with an alpha_max default was found: the scan is broken"
    assert [site for site in seen if site[1] != DEFAULT_ALPHA_MAX] == []


def test_limit_defaults_have_one_home():
    import dataclasses

    from omegaconf import OmegaConf

    from supportless.experiments.schema import LimitsConf
    from supportless.experiments.validate import validate
    from supportless.framework.problems.limits import Limits

    cfg = compose_app([])
    defaults = {f.name: f.default for f in dataclasses.fields(Limits)}
    assert OmegaConf.to_container(cfg.limits) == defaults
    assert {f.name: f.default for f in dataclasses.fields(LimitsConf)} == defaults
    assert validate(cfg).limits == Limits()


@pytest.mark.parametrize(
    "override, message",
    [
        ("limits.hausdorff=-0.1", "limits.hausdorff = -0.1 is outside (0, inf)"),
        ("limits.volume=0", "limits.volume = 0 is outside (0, inf)"),
        ("select.slicer_top_k=-1", "select.slicer_top_k = -1 is not an integer >= 0"),
        ("select.turns=0", "select.turns = 0 is not an integer >= 1"),
        ("select.finalists=-1", "select.finalists = -1 is not an integer >= 0"),
        ("printer.slicer_config=/nonexistent/profile.ini", "printer.slicer_config /nonexistent/profile.ini does not exist"),
    ],
)
def test_bad_limits_are_one_line_in_config_terms(override, message):
    from supportless.experiments.validate import validate

    with pytest.raises(ConfigError) as caught:
        validate(compose_app([override]))
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_limit_switched_off_is_not_a_constraint():
    from supportless.experiments.validate import validate

    settings = validate(compose_app(["limits.hausdorff=null", "limits.inverted=false"]))
    assert settings.limits.active == ("volume", "stretch", "overlap")


def test_the_front_preset_sweeps_the_hausdorff_limit_with_the_stretch_limit_off():
    cfg = compose_app(["+experiment=front"], hydra=True)
    limits = [float(v) for v in sweep_values("limits.hausdorff", cfg.hydra.sweeper.params["limits.hausdorff"])]
    assert limits[0] == 0.01 and limits[-1] == 0.25 and limits == sorted(limits)
    assert cfg.limits.stretch is None
    assert validate(compose_app(["+experiment=front", "limits.hausdorff=0.25"])).limits.active == ("hausdorff", "volume", "inverted", "overlap")
    # The box is widened past the default so that the Hausdorff limit is what binds.
    default = compose_app([])
    assert cfg.bounds.max_angle_deg > default.bounds.max_angle_deg and cfg.bounds.max_translation > default.bounds.max_translation


def test_the_pivot_choice_has_one_home_and_centroid_is_every_handles_default():
    from supportless.experiments.schema import HandlesConf, Pivot
    from supportless.framework.rigging.pivots import PIVOTS

    assert tuple(p.value for p in Pivot) == PIVOTS and HandlesConf.pivot.value == PIVOTS[0] == "centroid"
    for option in ("default", "auto"):
        cfg = compose_app([f"handles={option}"])
        assert cfg.handles.pivot == "centroid" and validate(cfg).pivot == "centroid"
    settings = validate(compose_app(["handles.pivot=joint"]))
    assert settings.pivot == "joint" and settings.problem_spec(3).pivot == "joint"


def test_the_judges_turns_and_finalists_have_one_home():
    from supportless.experiments.measure.slicer import DEFAULT_TURNS
    from supportless.experiments.schema import SelectConf
    from supportless.experiments.select import DEFAULT_FINALISTS
    from supportless.experiments.solve import Judge
    from supportless.experiments.validate import validate

    cfg = compose_app([])
    assert cfg.select.turns == SelectConf.turns == DEFAULT_TURNS
    assert cfg.select.finalists == SelectConf.finalists == DEFAULT_FINALISTS == Judge().finalists
    settings = validate(cfg)
    assert (settings.slicer_turns, settings.slicer_finalists, settings.slicer_profile) == (DEFAULT_TURNS, DEFAULT_FINALISTS, None)
    assert compose_app(["printer=y_up"]).printer.alpha_max is None  # the profile's or the default, like printer=default


@pytest.mark.skipif(shutil.which("prusa-slicer") is None, reason="prusa-slicer is not installed")
@pytest.mark.parametrize("alpha_override, threshold, expected_alpha, told", [
    ([], 35, 55.0, None),  # the profile's threshold becomes the energy's; the slicer keeps the profile's own
    (["printer.alpha_max=40"], 35, 40.0, 40.0),  # given explicitly: it wins, and the slicer is told 90 - 40
    ([], 0, 45.0, None),  # 0 is PrusaSlicer's automatic threshold: the energy keeps 45, the slicer its automatic
])
def test_the_profiles_threshold_is_the_energys_unless_alpha_max_is_given(tmp_path, alpha_override, threshold, expected_alpha, told):
    from supportless.experiments.validate import validate

    profile = tmp_path / "my printer.ini"
    profile.write_text(f"# my profile\nsupport_material_threshold = {threshold}\nfilament_density = 1.27\nlayer_height = 0.15\n")
    settings = validate(compose_app([f"printer.slicer_config={profile}", *alpha_override]))
    assert settings.alpha_max == expected_alpha and settings.slicer_alpha_max == told
    assert settings.slicer_profile.name == "my printer.ini"
    import hashlib

    assert settings.slicer_profile.sha256 == hashlib.sha256(profile.read_bytes()).hexdigest()
    assert settings.slicer_settings().filament_density == 1.27 and settings.slicer_settings().config == str(profile.resolve())
