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
    # The slicer's column leads (no run of this sweep sliced: a dash), then the column-cast proxy.
    assert "| optimizer=pso | 2 | 0 | 2 ± 1.414 | – | 40.0% ± 14.1% | 3.0% ± 1.4% |" in markdown
    assert "| support reduction (slicer) | support reduction (column-cast) | distortion (Hausdorff) |" in markdown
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
