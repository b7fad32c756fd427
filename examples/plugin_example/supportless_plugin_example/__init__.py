"""An example supportless plugin: the ``build_height`` energy and the ``random_search`` optimizer."""
