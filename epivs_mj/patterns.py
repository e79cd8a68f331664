"""Moved: the scene's square patterns are ``epivs_mj.world.patterns`` now.

This module forwards every name there (``epivs_mj.patterns.rendered_workspace`` as before) for one
version, with a ``DeprecationWarning``; see CHANGELOG.md for where each module went.
"""

from __future__ import annotations

import warnings

from epivs_mj.world import patterns as _moved


def __getattr__(name: str) -> object:
    warnings.warn("epivs_mj.patterns moved to epivs_mj.world.patterns", DeprecationWarning, stacklevel=2)
    return getattr(_moved, name)
