"""Moved: the scene's square patterns are ``epivs_mj.world.patterns`` now, split by concept into
``epivs_mj.world.{boards,layouts,corners,coding,visibility,workspace,waypoints}``.

This module forwards every name to the module that now holds it
(``epivs_mj.patterns.rendered_workspace`` as before) for one version, with a
``DeprecationWarning``; see CHANGELOG.md for where each module went.
"""

from __future__ import annotations

import warnings

from epivs_mj.world import boards, coding, corners, layouts, visibility, waypoints, workspace

#: The modules of the old ``patterns``, searched in this order (each name's home before the
#: modules that import it).
_HOMES = (boards, layouts, corners, coding, visibility, workspace, waypoints)


def __getattr__(name: str) -> object:
    for home in _HOMES:
        if name in vars(home):
            warnings.warn(f"epivs_mj.patterns moved to {home.__name__}", DeprecationWarning,
                          stacklevel=2)
            return vars(home)[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
