"""Plumbing: what every room uses and none of the geometry.

``atomic`` (every file written whole or not at all), ``cache`` (the on-disk
cache of array bundles, with a file lock per entry), ``threads`` (numba's
threading layer, chosen before any kernel runs), ``scratch`` (per-thread
scratch buffers of the compiled kernels) and ``textio`` (text files decoded
the same way whatever their encoding or line ends). Imports nothing else of
the framework but :mod:`..errors`.
"""
