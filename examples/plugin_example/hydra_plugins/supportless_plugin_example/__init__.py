"""Adds the plugin's configs to Hydra's search path.

Hydra imports every module under the ``hydra_plugins`` namespace package at
start-up; this one appends ``pkg://supportless_plugin_example.conf``, so
``energy=with_build_height`` and ``optimizer=random_search`` are found without
any flag. (Without it, users would pass
``hydra.searchpath=[pkg://supportless_plugin_example.conf]``.)
"""

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


class SupportlessPluginExampleSearchPath(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        search_path.append(provider="supportless-plugin-example", path="pkg://supportless_plugin_example.conf")
