"""The benchmark runner reaches every figure of docs/: each entry's command exists and
parses, `make bench-all` runs them all, and the docs name each command."""

from __future__ import annotations

import importlib.util
import re

from conftest import ROOT


def runner():
    from benchmarks import __main__ as runner

    return runner


def test_default_is_the_timing_suite_and_all_is_everything():
    r = runner()
    assert r.selection([]) == r.SUITE
    assert r.selection(["all"]) == {**r.SUITE, **r.OUTCOME}
    assert {"compare", "outcome", "bunny-seeds", "published"} <= set(r.OUTCOME)
    assert r.selection(["outcome", "cores"]) == {"outcome": r.OUTCOME["outcome"], "cores": r.SUITE["cores"]}
    error = r.selection(["nope"])
    assert isinstance(error, str) and error.startswith("error: unknown benchmark 'nope'") and "published" in error


def test_every_command_names_a_module_and_its_outcome_options_parse():
    from benchmarks import bench_outcome

    r = runner()
    for name, commands in r.EVERYTHING.items():
        for command in commands:
            assert importlib.util.find_spec(command[0]) is not None, (name, command)
            if command[0] == "benchmarks.bench_outcome":
                args = bench_outcome._parser().parse_args(command[1:])
                assert set(bench_outcome._expand(args.meshes)) <= set(bench_outcome.ALL), (name, command)


def test_make_bench_all_runs_everything_and_the_docs_name_each_command():
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^bench-all: .*\n\t\$\(BIN\)/python -m benchmarks all$", makefile, re.M)
    docs = (ROOT / "docs" / "benchmarks.md").read_text() + "".join(p.read_text() for p in (ROOT / "docs" / "bench").glob("*.md"))
    assert "make bench-all" in docs
    flat = " ".join(docs.split())  # commands may wrap over lines
    for name in runner().OUTCOME:
        assert f"python -m benchmarks {name}" in flat or any(
            f"python -m {' '.join(c)}" in flat for c in runner().OUTCOME[name]
        ), f"docs name no command for the {name!r} figures"
