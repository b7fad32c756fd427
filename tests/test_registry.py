"""Registries: decorator registration, strict names, entry-point plugins."""

import sys
import textwrap

import pytest

from supportless.framework.errors import ConfigError
from supportless.framework.registry import ENERGIES, OPTIMIZERS, Registry


def test_register_get_and_duplicate():
    reg = Registry("widget", "supportless.test-widgets")

    @reg.register("a", tag=1)
    def make_a():
        return "A"

    assert reg.create("a") == "A"
    assert reg.info("a") == {"tag": 1}
    with pytest.raises(ValueError, match="already registered"):
        reg.add("a", lambda: "other")
    reg.add("a", make_a)  # re-registering the same factory is harmless


def test_unknown_name_lists_known_ones():
    reg = Registry("widget", "supportless.test-widgets")
    reg.add("beta", object)
    reg.add("alpha", object)
    with pytest.raises(ConfigError, match=r"unknown widget 'gamma'; known widgets: alpha, beta"):
        reg.get("gamma")


def test_a_failed_load_fails_every_lookup_alike(tmp_path, monkeypatch):
    # An entry point whose module registers one name, then fails (a missing optional
    # dependency): the second lookup must not quietly find the half that was registered.
    (tmp_path / "half_broken_widgets.py").write_text(textwrap.dedent("""
        from test_registry_target import REG
        REG.add("good", lambda: "G")
        raise ImportError("optional dependency missing")
    """))
    (tmp_path / "test_registry_target.py").write_text(textwrap.dedent("""
        from supportless.framework.registry import Registry
        REG = Registry("widget", "supportless.test-half-broken")
    """))
    dist = tmp_path / "half_broken-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: half-broken\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[supportless.test-half-broken]\ngood = half_broken_widgets:Good\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from test_registry_target import REG

    for _ in range(2):
        with pytest.raises(ConfigError, match="optional dependency missing"):
            REG.get("good")
    sys.modules.pop("half_broken_widgets", None)
    sys.modules.pop("test_registry_target", None)


def test_builtin_terms_and_optimizers_are_registered():
    assert {"arap", "overhang", "intersection"} <= set(ENERGIES.names())
    assert {"pso", "nlopt"} <= set(OPTIMIZERS.names())


def test_builtins_come_through_the_entry_point_groups_plugins_use():
    from importlib import metadata

    energies = {ep.name: ep.value for ep in metadata.entry_points(group="supportless.energies")}
    optimizers = {ep.name: ep.value for ep in metadata.entry_points(group="supportless.optimizers")}
    assert energies["arap"] == "supportless.energies.arap:ArapEnergy"
    assert optimizers["pso"] == "supportless.optimizers.pso:ParticleSwarm"
    # The decorator's metadata survives the entry point registering the same factory.
    assert ENERGIES.info("arap") == {"kind": "distortion"}
    assert OPTIMIZERS.info("pso")["supports_resume"] is True


@pytest.mark.parametrize("group", ["supportless.energies", "supportless.optimizers"])
def test_third_party_entry_point(tmp_path, monkeypatch, group):
    """A throw-away distribution on a temporary path registers through its entry point."""
    package = tmp_path / "throwaway_plugin"
    package.mkdir()
    (package / "__init__.py").write_text(
        textwrap.dedent(
            """
            class Thing:
                name = "throwaway"
                def __init__(self, *args, **kwargs):
                    self.kwargs = kwargs
            """
        )
    )
    dist = tmp_path / "throwaway_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: throwaway-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[{group}]\nthrowaway = throwaway_plugin:Thing\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("thing", group)
    assert "throwaway" in reg.names()
    made = reg.create("throwaway", level=3)
    assert type(made).__module__ == "throwaway_plugin" and made.kwargs == {"level": 3}
    sys.modules.pop("throwaway_plugin", None)


def test_entry_point_cannot_shadow_a_builtin(tmp_path, monkeypatch):
    package = tmp_path / "shadow_plugin"
    package.mkdir()
    (package / "__init__.py").write_text("class Impostor:\n    pass\n")
    dist = tmp_path / "shadow_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: shadow-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[supportless.energies]\narap = shadow_plugin:Impostor\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("energy", "supportless.energies", plural="energies")
    from supportless.energies.arap import ArapEnergy

    reg.add("arap", ArapEnergy)
    # One line naming the entry point and the fix, on this lookup and every later one.
    for _ in range(2):
        with pytest.raises(ConfigError, match=r"entry point arap = shadow_plugin:Impostor .* clashes: .*'arap' is already registered") as caught:
            reg.names()
        assert "rename the entry point" in str(caught.value) and "\n" not in str(caught.value)
    sys.modules.pop("shadow_plugin", None)


def test_a_plugin_that_cannot_be_imported_is_one_line(tmp_path, monkeypatch):
    dist = tmp_path / "broken_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[supportless.test-broken]\nthing = no_such_module_anywhere:Thing\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("widget", "supportless.test-broken")
    with pytest.raises(ConfigError, match=r"thing = no_such_module_anywhere:Thing .* cannot be loaded \(ModuleNotFoundError"):
        reg.names()
