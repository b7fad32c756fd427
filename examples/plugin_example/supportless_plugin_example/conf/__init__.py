"""Hydra configs of the plugin, found through hydra_plugins.supportless_plugin_example."""
