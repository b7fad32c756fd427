"""Writing the report files (report.csv, report.md with its PNGs, self-contained report.html) and the ``supportless report`` command."""

from __future__ import annotations

import argparse
import base64
import csv
import html
import io
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from supportless.framework.plumbing.atomic import atomic_write_bytes, atomic_write_text
from supportless.framework.errors import ConfigError

from .compare import (
    Comparison, comparison_caption, comparison_csv, comparison_table, compare, configurations, configurations_csv, configurations_table,
)
from .load import OK_STATUSES, RunRow, find_runs, load_run
from .plots import Figure, ReferencePoint, report_plots
from .tables import (
    MODES_CAPTION, PLACEMENTS_CAPTION, SUMMARY_HEADINGS, compact_table, fmt, gallery, leading_column, modes_table, placements_table,
    relative, summarise, summary_columns, summary_table, table,
)

__all__ = ["Report", "Contents", "write_report", "write_csv", "write_comparison_csv", "write_markdown", "write_html", "main"]


@dataclass
class Report:
    """What :func:`write_report` wrote: ``files`` ("md", "html", "csv", plot keys) and the rows."""

    files: dict[str, Path]
    rows: list[RunRow]

    @property
    def failed(self) -> list[RunRow]:
        return [r for r in self.rows if not r.ok]


@dataclass
class Contents:
    """Everything the three writers show, computed once from the runs (the pages differ only in markup)."""

    directories: Sequence[str | Path]
    out_dir: Path
    base: Path  # run paths are shown relative to it
    rows: list[RunRow]
    table: tuple[list[str], list[list[Any]]]  # every column (the CSV)
    compact: tuple[list[str], list[list[Any]]]  # the pages' run table
    summary: tuple[list[str], list[list[str]]]
    leading: str  # the leading outcome column (tables.leading_column): the summary's first, the comparison's quantity
    configurations: tuple[list[str], list[list[str]]] | None  # median and range per configuration; None with a single run
    configurations_csv: tuple[list[str], list[list[Any]]] | None
    comparisons: list[Comparison]  # empty: fewer than two configurations to compare
    comparison_caption: str
    modes: tuple[list[str], list[list[str]]] | None
    placements: tuple[list[str], list[list[str]]] | None  # the joint search's placements, per run
    plots: dict[str, Figure]
    gallery: list[tuple[str, Path, Path]]

    @property
    def failed(self) -> list[RunRow]:
        return [r for r in self.rows if not r.ok]

    @property
    def title(self) -> str:
        return f"supportless report: {len(self.rows)} runs, {len(self.failed)} failed"

    @classmethod
    def of(cls, directories: Sequence[str | Path], out_dir: Path, paths: Sequence[Path], references: Sequence = ()) -> "Contents":
        rows = [load_run(p) for p in paths]
        base = Path(os.path.commonpath([str(p) for p in paths])) if len(paths) > 1 else paths[0].parent
        groups = summarise(rows)
        leading = leading_column(rows)
        found = configurations(rows)
        several = len(rows) > 1  # one run has no median worth a table
        return cls(
            directories=directories,
            out_dir=out_dir,
            base=base,
            rows=rows,
            table=table(rows, base),
            compact=compact_table(rows, base),
            summary=summary_table(groups, summary_columns(rows)),
            leading=leading,
            configurations=configurations_table(found, leading) if several else None,
            configurations_csv=configurations_csv(found, leading) if several else None,
            comparisons=compare(found, leading),
            comparison_caption=comparison_caption(found, leading),
            modes=modes_table(rows),
            placements=placements_table(rows, base),
            plots=report_plots(rows, groups, references),
            gallery=gallery(rows),
        )


def _check_writable(folder: Path) -> None:
    """Create ``folder`` and make sure files can be written there, before any work."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise ConfigError(
            f"the report folder {folder} cannot be written ({err.strerror or type(err).__name__})",
            "give a writable folder with --out",
        ) from None


def write_report(directories: Sequence[str | Path], out: str | Path | None = None, references: Sequence[ReferencePoint] = ()) -> Report:
    """Write report.md, report.html and report.csv for the runs under ``directories``;
    ``references`` (results from elsewhere) are drawn on the Pareto view."""
    paths = find_runs(directories)
    if not paths:
        raise ConfigError(
            f"no runs found under {', '.join(str(d) for d in directories)}",
            "give the output folder of a run (outputs/DATE/TIME) or of a sweep (multirun/DATE/TIME)",
        )
    out_dir = Path(out) if out is not None else (Path(directories[0]) if len(directories) == 1 else Path("report"))
    _check_writable(out_dir)
    contents = Contents.of(directories, out_dir, paths, references)
    written = {"csv": write_csv(contents)} | write_comparison_csv(contents)
    for key, figure in contents.plots.items():
        if figure.png is not None:
            written[key] = out_dir / f"report_{key}.png"
            atomic_write_bytes(written[key], figure.png)
    written["md"] = write_markdown(contents)
    written["html"] = write_html(contents)
    return Report(written, contents.rows)


# --------------------------------------------------------------------------- CSV


def _write_table_csv(path: Path, header: Sequence[str], body: Sequence[Sequence[Any]]) -> Path:
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for values in body:
        writer.writerow(["" if isinstance(v, float) and math.isnan(v) else v for v in values])
    atomic_write_text(path, buffer.getvalue())
    return path


def write_csv(contents: Contents) -> Path:
    """report.csv: every column, plain numbers (empty for unknown)."""
    return _write_table_csv(contents.out_dir / "report.csv", *contents.table)


def write_comparison_csv(contents: Contents) -> dict[str, Path]:
    """report_configurations.csv (median, quartiles and range of the leading outcome per
    configuration) and report_comparison.csv (each pair's paired difference), where the
    report has them: ``{"configurations_csv": path, "comparison_csv": path}``."""
    written = {}
    if contents.configurations_csv is not None:
        written["configurations_csv"] = _write_table_csv(contents.out_dir / "report_configurations.csv", *contents.configurations_csv)
    if contents.comparisons:
        written["comparison_csv"] = _write_table_csv(
            contents.out_dir / "report_comparison.csv", *comparison_csv(contents.comparisons, contents.leading)
        )
    return written


# --------------------------------------------------------------------------- Markdown


def _configurations_heading(contents: Contents) -> str:
    return f"Configurations: {SUMMARY_HEADINGS[contents.leading]}, median and range (min .. max) over meshes and seeds"


def _markdown_table(header: Sequence[str], body: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        return fmt(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in body]
    return "\n".join(lines)


def write_markdown(contents: Contents) -> Path:
    """report.md: the tables in Markdown, the plots as the PNG files beside it (written by :func:`write_report`)."""
    c, out_dir = contents, contents.out_dir
    md = [f"# {c.title}", "", "Folders: " + ", ".join(f"`{d}`" for d in c.directories), ""]
    md += ["## Groups (mean ± standard deviation over seeds)", "", _markdown_table(*c.summary), ""]
    if c.configurations is not None:
        md += [f"## {_configurations_heading(c)}", "", _markdown_table(*c.configurations), ""]
    if c.comparisons:
        md += ["## Comparison", "", c.comparison_caption, "", _markdown_table(*comparison_table(c.comparisons)), ""]
        md += [f"- {comparison.line}" for comparison in c.comparisons] + [""]
    if c.modes is not None:
        md += ["## Rest, orientation and deformation side by side", "", MODES_CAPTION, "", _markdown_table(*c.modes), ""]
    if c.placements is not None:
        md += ["## Placements of the joint search", "", PLACEMENTS_CAPTION, "", _markdown_table(*c.placements), ""]
    if c.failed:
        md += ["## Failed runs", ""] + [f"- `{relative(r.path, c.base)}` ({r.status}): {r.error}" for r in c.failed] + [""]
    md += ["## Runs", "", _markdown_table(*c.compact), "", "All columns: `report.csv`.", ""]
    for key, figure in c.plots.items():
        if figure.png is not None:
            md += [f"## {figure.caption}", "", f"![{figure.caption}](report_{key}.png)", ""]
        elif figure.note is not None:
            md += [f"## {figure.caption}", "", figure.note, ""]
    if c.gallery:
        md += ["## Best run per mesh", ""]
        for caption, before, after in c.gallery:
            md += [f"**{caption}**", "", f"![before]({relative(before, out_dir)}) ![after]({relative(after, out_dir)})", ""]
    path = out_dir / "report.md"
    atomic_write_text(path, "\n".join(md))
    return path


# --------------------------------------------------------------------------- HTML


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; white-space: nowrap; }
.wide { overflow-x: auto; max-width: 100%; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
tr.failed td { background: #fde8e8; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
.error { color: #a00; }
.note { font-style: italic; }
"""


def _html_table(header: Sequence[str], body: Sequence[Sequence[Any]], status_column: int | None = None) -> str:
    parts = ["<table>", "<thead><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr></thead>", "<tbody>"]
    for row in body:
        failed = status_column is not None and str(row[status_column]) not in OK_STATUSES
        opening = '<tr class="failed">' if failed else "<tr>"
        parts.append(opening + "".join(f"<td>{html.escape(fmt(v))}</td>" for v in row) + "</tr>")
    parts.append("</tbody></table>")
    return "\n".join(parts)


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def write_html(contents: Contents) -> Path:
    """report.html: self-contained (images embedded as data URIs, no script, no external resource)."""
    c = contents
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(c.title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{html.escape(c.title)}</h1>",
        "<p>Folders: " + ", ".join(f"<code>{html.escape(str(d))}</code>" for d in c.directories) + "</p>",
        "<h2>Groups (mean ± standard deviation over seeds)</h2>",
        _html_table(*c.summary),
    ]
    if c.configurations is not None:
        parts += [f"<h2>{html.escape(_configurations_heading(c))}</h2>", _html_table(*c.configurations)]
    if c.comparisons:
        parts += ["<h2>Comparison</h2>", f"<p>{html.escape(c.comparison_caption)}</p>", '<div class="wide">',
                  _html_table(*comparison_table(c.comparisons)), "</div>", "<ul>"]
        parts += [f"<li>{html.escape(comparison.line)}</li>" for comparison in c.comparisons]
        parts.append("</ul>")
    if c.modes is not None:
        parts += ["<h2>Rest, orientation and deformation side by side</h2>", f"<p>{html.escape(MODES_CAPTION)}</p>", _html_table(*c.modes)]
    if c.placements is not None:
        parts += ["<h2>Placements of the joint search</h2>", f"<p>{html.escape(PLACEMENTS_CAPTION)}</p>", '<div class="wide">',
                  _html_table(*c.placements), "</div>"]
    if c.failed:
        parts.append("<h2>Failed runs</h2><ul>")
        parts += [
            f"<li><code>{html.escape(relative(r.path, c.base))}</code> ({html.escape(r.status)}): "
            f"<span class=\"error\">{html.escape(str(r.error))}</span></li>"
            for r in c.failed
        ]
        parts.append("</ul>")
    parts += ["<h2>Runs</h2>", '<div class="wide">', _html_table(*c.compact, status_column=1), "</div>"]
    for figure in c.plots.values():
        if figure.png is not None:
            parts += [f"<h2>{html.escape(figure.caption)}</h2>", f'<img alt="{html.escape(figure.caption)}" src="{_data_uri(figure.png)}">']
        elif figure.note is not None:
            parts += [f"<h2>{html.escape(figure.caption)}</h2>", f'<p class="note">{html.escape(figure.note)}</p>']
    if c.gallery:
        parts.append("<h2>Best run per mesh</h2>")
        for caption, before, after in c.gallery:
            parts.append(f"<h3>{html.escape(caption)}</h3>")
            for name, image in (("before", before), ("after", after)):
                if image.is_file():
                    parts.append(f'<img alt="{name}: {html.escape(caption)}" src="{_data_uri(image.read_bytes())}">')
    parts.append("</body></html>")
    path = c.out_dir / "report.html"
    atomic_write_text(path, "\n".join(parts))
    return path


# --------------------------------------------------------------------------- command line


def main(argv: Sequence[str] | None = None) -> int:
    """``supportless report DIR [DIR ...] [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="supportless report", description="Compare runs and sweeps.")
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="run or sweep output folders")
    parser.add_argument("--out", metavar="DIR", help="where to write (default: the one DIR given, else ./report)")
    parser.add_argument(
        "--point", action="append", default=[], metavar="LABEL=R,H[,V]",
        help="a result from elsewhere on the Pareto view: support reduction, Hausdorff and volume change in per cent "
             "(e.g. prototype=41.5,22,0.04); may repeat",
    )
    args = parser.parse_args(argv)
    references = [ReferencePoint.parse(text) for text in args.point]
    report = write_report(args.dirs, args.out, references)
    files = report.files
    print(f"report of {len(report.rows)} runs ({len(report.failed)} failed): {files['md']}, {files['html']}, {files['csv']}")
    return 0
