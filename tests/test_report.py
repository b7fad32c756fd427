"""Reports from hand-made run folders: rows, groups, failures, Pareto front, self-contained HTML.

The folders mimic what the app writes (result.json, history.jsonl,
.hydra/overrides.yaml, error.json) with values chosen here, so every
expected number is computed by hand, not by the report code.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from supportless.experiments import report


def tiny_png(colour: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(1.5, 1.0))
    axes.add_patch(plt.Rectangle((0, 0), 1, 1, color=colour))
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=40)
    plt.close(figure)
    return buffer.getvalue()


def make_run(path: Path, *, optimizer: str, seed: int, objective: float, reduction: float, hausdorff: float,
             mesh: str = "arch", extra_overrides: tuple[str, ...] = (), seconds: float = 1.0) -> Path:
    path.mkdir(parents=True)
    (path / ".hydra").mkdir()
    overrides = [f"optimizer={optimizer}", f"seed={seed}", "budget=100", *extra_overrides]
    (path / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    result = {
        "status": "max_evaluations", "success": True, "seed": seed, "evaluations": 100, "seconds": seconds,
        "mesh": {"name": mesh}, "optimizer": {"name": optimizer, "label": optimizer}, "energy": {"label": "all_terms"},
        "objective": {"before": 2 * objective, "after": objective},
        "terms": {"after": {"arap": objective / 2, "overhang": objective / 2}},
        "metrics": {
            "before": {"support_volume": 100.0},
            "after": {"support_volume": 100.0 * (1 - reduction), "support_reduction": reduction, "hausdorff_rel": hausdorff},
        },
        "config": {"mesh": {"name": mesh}},
    }
    (path / "result.json").write_text(json.dumps(result))
    history = [{"iteration": i + 1, "nfev": 25 * (i + 1), "best": objective * (4 - i), "terms": {}} for i in range(4)]
    (path / "history.jsonl").write_text("".join(json.dumps(h) + "\n" for h in history))
    (path / "before.png").write_bytes(tiny_png("grey"))
    (path / "after.png").write_bytes(tiny_png("red"))
    return path


@pytest.fixture
def sweep(tmp_path) -> Path:
    root = tmp_path / "multirun" / "sweep"
    root.mkdir(parents=True)
    (root / "multirun.yaml").write_text("hydra: {}\n")
    make_run(root / "0", optimizer="pso", seed=0, objective=1.0, reduction=0.30, hausdorff=0.02)
    make_run(root / "1", optimizer="pso", seed=1, objective=3.0, reduction=0.50, hausdorff=0.04)
    make_run(root / "2", optimizer="bobyqa", seed=0, objective=5.0, reduction=0.10, hausdorff=0.01, seconds=2.0)
    # A failed job (error.json), a crashed one (.hydra only) and a killed one (still "running").
    failed = root / "3"
    (failed / ".hydra").mkdir(parents=True)
    (failed / ".hydra" / "overrides.yaml").write_text("- optimizer=cobyla\n- seed=0\n- budget=100\n")
    (failed / "error.json").write_text(json.dumps({"status": "failed", "error": "mesh file x.stl is empty. Fix: export it again"}))
    crashed = root / "4"
    (crashed / ".hydra").mkdir(parents=True)
    (crashed / ".hydra" / "overrides.yaml").write_text("- optimizer=isres\n- seed=0\n- budget=100\n")
    killed = make_run(root / "5", optimizer="sbplx", seed=0, objective=9.0, reduction=0.0, hausdorff=0.0)
    data = json.loads((killed / "result.json").read_text())
    data["status"] = "running"
    (killed / "result.json").write_text(json.dumps(data))
    # Hidden folders (submitit's logs) are not runs.
    (root / ".submitit" / "123").mkdir(parents=True)
    (root / ".submitit" / "123" / "result.json").write_text("{}")
    return root


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def test_rows_statuses_and_errors(sweep, tmp_path):
    written = report.write_report([sweep], tmp_path / "out")
    rows = read_csv(written.files["csv"])
    assert [r["run"] for r in rows] == ["0", "1", "2", "3", "4", "5"]
    assert [r["status"] for r in rows] == ["max_evaluations"] * 3 + ["failed"] * 3
    assert rows[3]["error"] == "mesh file x.stl is empty. Fix: export it again"
    assert "no result.json" in rows[4]["error"]
    assert "killed while running" in rows[5]["error"]
    assert [r["optimizer"] for r in rows[:3]] == ["pso", "pso", "bobyqa"]
    assert float(rows[1]["support_reduction"]) == 0.5 and float(rows[1]["term_arap"]) == 1.5
    # Swept columns come from .hydra/overrides.yaml; the constant budget is kept in the CSV.
    assert all(r["budget"] == "100" for r in rows)
    assert len(written.failed) == 3


def test_groups_average_over_seeds(sweep):
    rows = [report.load_run(p) for p in report.find_runs([sweep])]
    groups = {g.label: g for g in report.summarise(rows)}
    assert set(groups) == {"optimizer=pso", "optimizer=bobyqa", "optimizer=cobyla", "optimizer=isres", "optimizer=sbplx"}
    mean, spread, n = groups["optimizer=pso"].stats("objective")
    assert (mean, n) == (2.0, 2)
    assert spread == pytest.approx(math.sqrt(2.0))  # sample std of 1 and 3
    mean, spread, n = groups["optimizer=pso"].stats("support_reduction")
    assert mean == pytest.approx(0.4) and spread == pytest.approx(math.sqrt(0.02))
    mean, spread, n = groups["optimizer=bobyqa"].stats("seconds")
    assert (mean, n) == (2.0, 1) and math.isnan(spread)
    assert groups["optimizer=cobyla"].stats("objective")[2] == 0


def test_markdown_lists_failures_and_summaries(sweep, tmp_path):
    written = report.write_report([sweep], tmp_path / "out")
    markdown = written.files["md"].read_text()
    assert "6 runs, 3 failed" in markdown
    assert "- `3` (failed): mesh file x.stl is empty" in markdown
    # The leading outcome comes first: no run of this sweep sliced, so the column-cast proxy
    # (and no column of dashes for the slicer); the objective after the distortion.
    assert "| optimizer=pso | 2 | 0 | 40.0% ± 14.1% | 3.0% ± 1.4% | – | 2 ± 1.414 |" in markdown
    assert "| group | runs | failed | support reduction (column-cast) | distortion (Hausdorff) |" in markdown
    assert "support reduction (slicer)" not in markdown
    import matplotlib.image

    for plot in ("report_convergence.png", "report_pareto.png", "report_meshes.png"):
        assert f"]({plot})" in markdown and (tmp_path / "out" / plot).is_file()
        picture = matplotlib.image.imread(tmp_path / "out" / plot)  # decodes, and is drawn on
        assert min(picture.shape[:2]) >= 200 and picture[..., :3].std() > 0.02, plot


def test_pareto_front_by_hand():
    distortion = np.array([0.10, 0.20, 0.30, 0.05, 0.30])
    reduction = np.array([0.50, 0.40, 0.90, 0.10, 0.20])
    # (0.2, 0.4) is dominated by (0.1, 0.5); (0.3, 0.2) by (0.3, 0.9).
    assert report.pareto_front(distortion, reduction).tolist() == [3, 0, 2]


def test_missing_folder_and_empty_folder_are_errors(tmp_path):
    from supportless.framework.errors import ConfigError

    with pytest.raises(ConfigError, match="does not exist"):
        report.write_report([tmp_path / "nope"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no runs found"):
        report.write_report([tmp_path / "empty"])


def test_command_line(sweep, tmp_path, capsys):
    from supportless.experiments import cli

    assert cli.main(["report", str(sweep), "--out", str(tmp_path / "cli")]) == 0
    assert "report of 6 runs (3 failed)" in capsys.readouterr().out
    assert cli.main(["report", str(tmp_path / "nope")]) == 2
    assert capsys.readouterr().err.startswith("error: report folder")
    # An --out that cannot be a folder (a file is in the way): one line, exit 2.
    (tmp_path / "a_file").write_text("")
    assert cli.main(["report", str(sweep), "--out", str(tmp_path / "a_file")]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot be written" in err and "--out" in err and "\n" not in err and "Traceback" not in err


def test_a_folder_reused_after_a_failure_reports_the_later_success(sweep, tmp_path):
    import os

    run = next(p for p in sorted(sweep.iterdir()) if (p / "result.json").exists() and not (p / "error.json").exists())
    (run / "error.json").write_text('{"status": "failed", "error": "an earlier run in this folder"}')
    old = os.stat(run / "result.json").st_mtime - 10.0
    os.utime(run / "error.json", (old, old))
    assert report.load_run(run).status == "max_evaluations"


def embedded_images(html: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)]


def test_html_is_self_contained_and_every_image_decodes(sweep, tmp_path):
    import matplotlib.image

    written = report.write_report([sweep], tmp_path / "out")
    html = written.files["html"].read_text()
    # Nothing is fetched: every src is a data URI, no stylesheet or script links.
    assert re.findall(r'src="(?!data:)', html) == []
    assert "<link" not in html and "<script" not in html and "href=" not in html
    images = embedded_images(html)
    assert len(images) == 3 + 2  # three plots, the best run's before/after for the one mesh
    for png in images:
        pixels = matplotlib.image.imread(io.BytesIO(png), format="png")
        assert pixels.ndim == 3 and pixels.shape[0] > 10 and pixels.shape[1] > 10


def test_slicer_columns_appear_only_when_measured(sweep, tmp_path):
    data = json.loads((sweep / "0" / "result.json").read_text())
    data["slicer"] = {"before": {"slicer_support_mm": 200.0}, "after": {"slicer_support_mm": 150.0, "slicer_support_reduction": 0.25}}
    (sweep / "0" / "result.json").write_text(json.dumps(data))
    rows = read_csv(report.write_report([sweep], tmp_path / "out").files["csv"])
    assert (rows[0]["slicer_support_before"], rows[0]["slicer_support_after"], rows[0]["slicer_support_reduction"]) == ("200.0", "150.0", "0.25")
    assert rows[1]["slicer_support_reduction"] == ""  # not measured: empty, not zero
    markdown = (tmp_path / "out" / "report.md").read_text()
    assert "slicer_support_reduction" in markdown
    (sweep / "0" / "result.json").write_text(json.dumps({**data, "slicer": None}))
    assert "slicer_support" not in report.write_report([sweep], tmp_path / "out2").files["md"].read_text()


def test_modes_side_by_side(tmp_path):
    """Rest, orientation only, deformation only and both, per mesh: medians by hand."""
    cases = {"orient": (0.5, 0.0), "deform": (0.2, 0.03), "orient_deform": (0.7, 0.02)}
    for i, (mode, (reduction, hausdorff)) in enumerate(cases.items()):
        for seed in (0, 1):
            run = make_run(tmp_path / "sweep" / f"{i}{seed}", optimizer="pso", seed=seed, objective=1.0,
                           reduction=reduction + 0.1 * seed, hausdorff=hausdorff, extra_overrides=(f"mode={mode}",))
            result = json.loads((run / "result.json").read_text())
            result["mode"] = mode
            (run / "result.json").write_text(json.dumps(result))
    report.write_report([tmp_path / "sweep"], tmp_path / "out")
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Rest, orientation and deformation side by side" in md
    row = next(line for line in md.splitlines() if line.startswith("| arch |"))
    # Median reduction of (0.5, 0.6) is 0.55: support 100 * (1 - 0.55) = 45.
    assert row.split("|")[2].strip() == "100"
    assert "45 (-55.0%)" in row.split("|")[3]
    assert "75 (-25.0%)" in row.split("|")[4] and "Hausdorff 3.0%" in row.split("|")[4]
    assert "25 (-75.0%)" in row.split("|")[5]
    html_text = (tmp_path / "out" / "report.html").read_text()
    assert "orientation only" in html_text


def test_no_modes_table_for_plain_deformation_sweeps(sweep, tmp_path):
    report.write_report([sweep], tmp_path / "plain")
    assert "side by side" not in (tmp_path / "plain" / "report.md").read_text()


def test_the_pareto_view_reads_the_slicer_where_every_run_measured_it(tmp_path):
    from pathlib import Path

    from supportless.experiments.report.load import RunRow
    from supportless.experiments.report.plots import _reduction_source

    def row(slicer):
        result = {"metrics": {"after": {"support_reduction": 0.5, "hausdorff_rel": 0.02}}}
        if slicer is not None:
            result["slicer"] = {"after": {"slicer_support_reduction": slicer}}
        return RunRow(Path(tmp_path), "max_evaluations", None, {}, result)

    source, label = _reduction_source([row(0.1), row(-0.05)])
    assert source == ("slicer", "after", "slicer_support_reduction") and "PrusaSlicer" in label
    source, label = _reduction_source([row(0.1), row(None)])
    assert source == ("metrics", "after", "support_reduction") and "column-cast" in label


def test_the_slicer_figures_carry_their_turn_noise(tmp_path, monkeypatch):
    """The Pareto view and the per-mesh bars draw the judge's turn noise as error bars
    (the bars' in quadrature with the seeds' std), and the table has mean, spread and grams."""
    from pathlib import Path

    from supportless.experiments.report import plots
    from supportless.experiments.report.load import RunRow
    from supportless.experiments.report.tables import METRIC_COLUMNS

    def row(seed, reduction, noise):
        result = {"metrics": {"after": {"support_reduction": 0.5, "hausdorff_rel": 0.02, "volume_change_rel": 0.001}},
                  "slicer": {"before": {"slicer_support_mm": 100.0, "slicer_support_min_mm": 90.0, "slicer_support_max_mm": 110.0},
                             "after": {"slicer_support_reduction": reduction, "slicer_support_reduction_noise": noise}},
                  "mesh": {"name": "cow"}, "optimizer": {"label": "pso"}, "energy": {"label": "default"}, "seed": seed}
        return RunRow(Path(tmp_path), "max_evaluations", None, {}, result)

    rows = [row(0, 0.10, 0.03), row(1, 0.14, 0.05)]
    assert [plots._noise(r, ("slicer", "after", "slicer_support_reduction")) for r in rows] == [0.03, 0.05]
    assert plots._noise(rows[0], ("metrics", "after", "support_reduction")) == 0.0
    drawn = {}
    import matplotlib.axes

    real_bar, real_errorbar = matplotlib.axes.Axes.bar, matplotlib.axes.Axes.errorbar
    monkeypatch.setattr(matplotlib.axes.Axes, "bar", lambda self, x, h, w, **kw: drawn.setdefault("bar", (list(h), kw["yerr"])) and real_bar(self, x, h, w, **kw))
    monkeypatch.setattr(matplotlib.axes.Axes, "errorbar", lambda self, x, y, **kw: drawn.setdefault("errorbar", (list(y), kw["yerr"])) and real_errorbar(self, x, y, **kw))
    assert plots.plot_mesh_bars(rows) is not None
    heights, errors = drawn["bar"]
    assert heights == [pytest.approx(12.0)]
    assert errors == [pytest.approx(math.hypot(np.std([10.0, 14.0], ddof=1), 4.0))]
    group = type("G", (), {"label": "pso", "ok_rows": rows})()
    drawn.clear()  # (bar draws its own error bars through errorbar)
    assert plots.plot_pareto(rows, [group]) is not None
    assert drawn["errorbar"] == ([pytest.approx(10.0), pytest.approx(14.0)], [pytest.approx(3.0), pytest.approx(5.0)])
    columns = {name for name, _, _ in METRIC_COLUMNS}
    assert {"slicer_support_before_min", "slicer_support_after_max", "slicer_support_after_g", "slicer_support_reduction_noise"} <= columns


def test_reference_points_parse_and_reach_the_pareto_view(sweep, tmp_path):
    from supportless.experiments.report.plots import ReferencePoint
    from supportless.framework.errors import ConfigError

    point = ReferencePoint.parse("prototype=41.5,22,0.04")
    assert point == ReferencePoint("prototype", 0.415, 0.22, 0.0004)
    assert ReferencePoint.parse("x=10,5").volume_change != ReferencePoint.parse("x=10,5").volume_change  # NaN: no volume
    for bad in ("41.5,22", "p=41.5", "p=a,b", "=1,2"):
        with pytest.raises(ConfigError, match="LABEL=REDUCTION,HAUSDORFF"):
            ReferencePoint.parse(bad)
    plain = report.write_report([sweep], tmp_path / "plain")
    marked = report.write_report([sweep], tmp_path / "marked", [point])
    assert plain.files["pareto"].read_bytes() != marked.files["pareto"].read_bytes()


def test_report_command_takes_points(sweep, tmp_path, capsys):
    from supportless.experiments.report.write import main

    assert main([str(sweep), "--out", str(tmp_path / "cli"), "--point", "prototype=41.5,22,0.04"]) == 0
    assert (tmp_path / "cli" / "report_pareto.png").is_file()


def test_the_strain_percentiles_and_the_strain_limit_are_columns(sweep, tmp_path):
    data = json.loads((sweep / "0" / "result.json").read_text())
    data["metrics"]["after"].update({"strain_p50": 0.001, "strain_p90": 0.05, "strain_p99": 0.19, "strain_max": 0.81})
    data["limits"] = {"values": {"strain": {"limit": 0.2, "value": 0.19, "margin": 0.05}}, "binding": "strain", "step_back": 1.0}
    (sweep / "0" / "result.json").write_text(json.dumps(data))
    rows = read_csv(report.write_report([sweep], tmp_path / "out").files["csv"])
    assert [rows[0][k] for k in ("strain_p50", "strain_p90", "strain_p99", "strain_max", "limit_strain")] == [
        "0.001", "0.05", "0.19", "0.81", "0.19",
    ]
    assert rows[1]["strain_p99"] == ""  # not measured: empty, not zero
    assert "strain_p99" in (tmp_path / "out" / "report.md").read_text()


def test_the_report_lists_each_placement_of_a_joint_search(tmp_path):
    """result.json's placements become one line each: support alone and after deformation,
    a one-turn figure marked as such, and the placement returned starred."""
    from supportless.experiments.report.load import RunRow
    from supportless.experiments.report.tables import placements_table

    def figure(mm, turns):
        return {"slicer_support_mm": mm, "turns_sliced": turns}

    placements = [
        {"label": "as given", "turn": "kept upright", "energy": 1.5, "alone": figure(1849.0, 4), "deformed": figure(1328.0, 1), "evaluations": 100},
        {"label": "turn 1", "turn": "turned upside down", "energy": 0.1, "alone": figure(349.0, 4), "deformed": figure(45.0, 4), "evaluations": 100},
    ]
    joint = RunRow(tmp_path / "a", "max_evaluations", None, {}, {"placements": placements, "orientation": {"turn": "turned upside down"},
                                                                   "mesh": {"name": "figure"}})
    plain = RunRow(tmp_path / "b", "max_evaluations", None, {}, {"placements": None, "mesh": {"name": "figure"}})
    header, body = placements_table([joint, plain], tmp_path)
    assert len(body) == 2 and header[5:7] == ["support alone mm", "after deformation mm"]
    assert body[0][5:7] == ["1849", "1328 (1 turn)"] and body[0][-1] == ""
    assert body[1][2:4] == ["turn 1", "turned upside down"] and body[1][5:7] == ["349", "45"] and body[1][-1] == "*"
    assert placements_table([plain], tmp_path) is None


# --------------------------------------------------------------------------- comparison


def test_a_constant_paired_difference_is_found_exactly():
    """first = second + 5 on every pair: every resample's mean is 5, so the interval is [5, 5]."""
    from supportless.experiments.report.compare import LARGER_THAN_NOISE, paired_difference, verdict_line

    second = np.array([1.0, 4.0, 2.0, 8.0, 5.0, 7.0])
    found = paired_difference(second + 5.0, second)
    assert (found.n, found.mean, found.median, found.low, found.high) == (6, 5.0, 5.0, 5.0, 5.0)
    assert found.larger_than_noise and not found.inside_noise and found.verdict == LARGER_THAN_NOISE
    # A missing run (NaN on either side) drops its pair, not the comparison.
    assert paired_difference([6.0, math.nan, 13.0], [1.0, 3.0, 8.0]).n == 2
    # The other way round, in words: more support, by 12.5 points (fractions 0.125 exactly).
    reductions = np.array([0.25, 0.5, 0.75])
    assert verdict_line("A", "B", paired_difference(reductions - 0.125, reductions)) == (
        "A needs 12.5 points more support than B on the same 3 mesh/seed pairs (95 % interval 12.5 to 12.5): larger than the noise"
    )


def test_identical_values_are_inside_the_noise():
    from supportless.experiments.report.compare import INSIDE_NOISE, paired_difference, verdict_line

    values = [0.3, 0.1, 0.45, 0.2]
    found = paired_difference(values, values)
    assert (found.n, found.mean, found.low, found.high) == (4, 0.0, 0.0, 0.0)
    assert found.inside_noise and not found.larger_than_noise and found.verdict == INSIDE_NOISE
    assert verdict_line("A", "B", found) == (
        "A and B need the same support on the same 4 mesh/seed pairs (95 % interval 0.0 to 0.0): inside the noise, no difference shown"
    )
    # Differences of both signs around a small mean (1.5 points): the interval holds zero.
    mixed = paired_difference([0.0, 0.22, 0.06, 0.18], [0.1, 0.1, 0.1, 0.1])
    assert mixed.mean == pytest.approx(0.015) and mixed.low < 0 < mixed.high and mixed.inside_noise
    assert re.fullmatch(r"A needs 1\.5 points less support than B on the same 4 mesh/seed pairs "
                        r"\(95 % interval -[\d.]+ to [\d.]+\): inside the noise, no difference shown", verdict_line("A", "B", mixed))


def test_the_bootstrap_interval_matches_the_enumerated_bootstrap():
    """Differences -1, 0, 2, 5 (mean 1.5, median 1 by hand): the 4**4 = 256 equally likely
    resamples are enumerated here, and the sampled interval's ends must fall between the
    exact distribution's 2 % and 3 % (97 % and 98 %) quantiles."""
    import itertools

    from supportless.experiments.report.compare import paired_difference

    differences = np.array([-1.0, 0.0, 2.0, 5.0])
    second = np.array([10.0, 20.0, 30.0, 40.0])
    found = paired_difference(second + differences, second, resamples=20000, seed=3)
    assert (found.n, found.mean, found.median) == (4, 1.5, 1.0)
    means = np.sort([np.mean(pick) for pick in itertools.product(differences, repeat=4)])

    def exact_quantile(p: float) -> float:  # the smallest mean whose share of resamples at or below it reaches p
        return float(means[math.ceil(p * means.size) - 1])

    assert means.size == 256 and exact_quantile(0.02) > -1.0  # not simply the smallest mean
    assert exact_quantile(0.02) - 1e-12 <= found.low <= exact_quantile(0.03) + 1e-12
    assert exact_quantile(0.97) - 1e-12 <= found.high <= exact_quantile(0.98) + 1e-12
    # The same seed gives the same interval: the report is reproducible.
    assert paired_difference(second + differences, second, resamples=20000, seed=3) == found


def test_fewer_than_two_matched_pairs_say_so():
    from supportless.experiments.report.compare import TOO_FEW_PAIRS, paired_difference, verdict_line

    one = paired_difference([0.5, math.nan], [0.2, 0.1])
    assert one.n == 1 and one.mean == pytest.approx(0.3) and math.isnan(one.low) and one.verdict == TOO_FEW_PAIRS
    assert not one.inside_noise and not one.larger_than_noise
    assert verdict_line("A", "B", one) == "A and B share only 1 mesh/seed pair: too few to compare (2 needed)."
    assert verdict_line("A", "B", paired_difference([], [])) == "A and B share no mesh/seed pair: nothing to compare."


#: (bobyqa's reduction, pso's lead over it) per (mesh, seed); cobyla equals bobyqa exactly.
COMPARED = {
    ("arch", 0): (0.10, 0.10), ("arch", 1): (0.12, 0.12), ("arch", 2): (0.14, 0.11),
    ("cantilever", 0): (0.30, 0.09), ("cantilever", 1): (0.28, 0.13), ("cantilever", 2): (0.35, 0.11),
}


def compared_sweep(root: Path) -> Path:
    """Three configurations x two meshes x three seeds, and one pso run that no other
    configuration has (seed 3 on the arch, with a large reduction): matched runs only."""
    job = 0
    for optimizer in ("bobyqa", "pso", "cobyla"):
        for (mesh, seed), (base, lead) in COMPARED.items():
            reduction = base + lead if optimizer == "pso" else base
            make_run(root / str(job), optimizer=optimizer, seed=seed, objective=1.0, reduction=reduction, hausdorff=0.01,
                     mesh=mesh, extra_overrides=(f"mesh={mesh}",))
            job += 1
    make_run(root / str(job), optimizer="pso", seed=3, objective=1.0, reduction=0.9, hausdorff=0.01, mesh="arch", extra_overrides=("mesh=arch",))
    return root


def test_the_report_says_which_configuration_needs_less_support(tmp_path):
    """pso leads bobyqa by 0.10, 0.12, 0.11, 0.09, 0.13, 0.11 on the six shared pairs: a mean of
    11.0 points, every resample's mean within 9 to 13; cobyla and bobyqa are identical."""
    written = report.write_report([compared_sweep(tmp_path / "sweep")], tmp_path / "out")
    md = written.files["md"].read_text()
    assert "## Comparison" in md
    line = next(text for text in md.splitlines() if text.startswith("- optimizer=pso needs") and "optimizer=bobyqa" in text)
    match = re.fullmatch(
        r"- optimizer=pso needs 11\.0 points less support than optimizer=bobyqa on the same 6 mesh/seed pairs "
        r"\(95 % interval (-?[\d.]+) to (-?[\d.]+)\): larger than the noise", line,
    )
    assert match, line
    low, high = float(match.group(1)), float(match.group(2))
    assert 9.0 <= low < 11.0 < high <= 13.0
    assert ("- optimizer=bobyqa and optimizer=cobyla need the same support on the same 6 mesh/seed pairs "
            "(95 % interval 0.0 to 0.0): inside the noise, no difference shown") in md
    # The configurations' medians over meshes and seeds, pso's unmatched run included:
    # 0.20, 0.24, 0.25, 0.39, 0.41, 0.46, 0.90 -> 0.39.
    assert "| optimizer=pso | 7 | 0 | 2 | 39.0% | 20.0% .. 90.0% |" in md
    assert "| optimizer=bobyqa | 6 | 0 | 2 | 21.0% | 10.0% .. 35.0% |" in md  # (0.14 + 0.28) / 2
    html_text = written.files["html"].read_text()
    assert "<h2>Comparison</h2>" in html_text and line[2:] in html_text
    configurations = {r["configuration"]: r for r in read_csv(written.files["configurations_csv"])}
    assert float(configurations["optimizer=pso"]["median"]) == pytest.approx(0.39) and configurations["optimizer=pso"]["values"] == "7"
    pairs = read_csv(written.files["comparison_csv"])
    assert len(pairs) == 3  # every pair of three configurations
    pso = next(r for r in pairs if r["first"] == "optimizer=pso" and r["second"] == "optimizer=bobyqa")
    assert (pso["pairs"], pso["larger_than_noise"], pso["quantity"]) == ("6", "True", "support_reduction")
    assert float(pso["mean_difference"]) == pytest.approx(0.11)
    # The same runs give the same report, interval and all.
    assert report.write_report([tmp_path / "sweep"], tmp_path / "again").files["md"].read_text().replace(
        str(tmp_path / "again"), str(tmp_path / "out")) == md


def test_the_slicer_leads_the_summary_and_the_comparison(tmp_path):
    """Where a slicer judged every run its figure is the first metric column and the compared
    quantity, even where the column-cast proxy says the opposite."""
    root = tmp_path / "sweep"
    for job, (optimizer, seed, column_cast, slicer) in enumerate(
        [("pso", 0, 0.5, 0.10), ("pso", 1, 0.6, 0.12), ("bobyqa", 0, 0.2, 0.30), ("bobyqa", 1, 0.1, 0.31)]
    ):
        run = make_run(root / str(job), optimizer=optimizer, seed=seed, objective=1.0, reduction=column_cast, hausdorff=0.01)
        data = json.loads((run / "result.json").read_text())
        data["slicer"] = {"before": {"slicer_support_mm": 100.0}, "after": {"slicer_support_mm": 100.0 * (1 - slicer), "slicer_support_reduction": slicer}}
        (run / "result.json").write_text(json.dumps(data))
    md = report.write_report([root], tmp_path / "out").files["md"].read_text()
    assert "| group | runs | failed | support reduction (slicer) | support reduction (column-cast) |" in md
    assert "| configuration | runs | failed | meshes | support reduction (slicer): median | min .. max |" in md
    # bobyqa - pso by the slicer: 0.20 and 0.19, a mean of 19.5 points.
    assert "- optimizer=bobyqa needs 19.5 points less support than optimizer=pso on the same 2 mesh/seed pairs" in md
    assert "Support reduction (slicer), the report's leading outcome" in md


def test_runs_that_all_kept_their_rest_shape_say_so_instead_of_a_plot(tmp_path):
    """A 2 x 2 sweep whose judge kept the rest shape in every run: support 0, distortion at
    rounding noise (7e-14). The two support plots are a sentence, not an axis of noise."""
    from supportless.experiments.report.plots import REST_SHAPE_NOTE

    root = tmp_path / "sweep"
    for job, (optimizer, seed) in enumerate([("pso", 0), ("pso", 1), ("cmaes", 0), ("cmaes", 1)]):
        run = make_run(root / str(job), optimizer=optimizer, seed=seed, objective=1.0, reduction=0.0, hausdorff=6.8e-14 + 1e-15 * job)
        data = json.loads((run / "result.json").read_text())
        data["selection"] = {"judged_by": "slicer", "chosen": 1, "candidates": [{"source": "optimum"}, {"source": "rest"}]}
        data["slicer"] = {"before": {"slicer_support_mm": 80.0}, "after": {"slicer_support_mm": 80.0, "slicer_support_reduction": 0.0}}
        (run / "result.json").write_text(json.dumps(data))
    written = report.write_report([root], tmp_path / "out")
    md = written.files["md"].read_text()
    assert REST_SHAPE_NOTE == "Every run kept its rest shape: no candidate needed less support within the limits; nothing to plot."
    assert md.count(REST_SHAPE_NOTE) == 2  # the Pareto view and the bars per mesh
    assert "## Support reduction against distortion (Pareto view)\n\n" + REST_SHAPE_NOTE in md
    assert "report_pareto.png" not in md and "report_meshes.png" not in md and "pareto" not in written.files
    assert not (tmp_path / "out" / "report_pareto.png").exists()
    html_text = written.files["html"].read_text()
    assert html_text.count(REST_SHAPE_NOTE) == 2
    assert len(embedded_images(html_text)) == 1 + 2  # convergence (the search did run) and the best run's pictures
    assert "inside the noise, no difference shown" in md


def test_which_runs_kept_their_rest_shape(tmp_path):
    """The judge's "rest" pick, or no change in shape and support; a turn alone (support
    changed, shape not) or a deformation did not keep the rest shape."""
    from supportless.experiments.report.load import RunRow
    from supportless.experiments.report.plots import all_kept_rest_shape, kept_rest_shape

    def row(reduction, hausdorff, chosen=None, status="max_evaluations"):
        result = {"metrics": {"after": {"support_reduction": reduction, "hausdorff_rel": hausdorff, "volume_change_rel": 0.0}}}
        if chosen is not None:
            result["selection"] = {"chosen": 0, "candidates": [{"source": chosen}]}
        return RunRow(tmp_path, status, None, {}, result)

    assert kept_rest_shape(row(0.0, 7e-14)) and kept_rest_shape(row(0.0, 0.03, chosen="rest"))
    assert not kept_rest_shape(row(0.2, 0.0))  # a turn alone
    assert not kept_rest_shape(row(0.0, 0.02, chosen="optimum")) and not kept_rest_shape(row(0.1, 0.02))
    assert all_kept_rest_shape([row(0.0, 1e-13), row(0.3, 0.02, status="failed")])  # finished runs only
    assert not all_kept_rest_shape([row(0.0, 1e-13), row(0.3, 0.02)]) and not all_kept_rest_shape([])
