"""gridfuse core: observations, blackboard, sensor models, occupancy grids and fusion.

The package follows Part 3 of the 1994 thesis on multi-sensor IR fusion through occupancy
grids (sections 3.3-3.4, Appendices A and C). Nothing in ``framework`` imports ``plugins``.
"""

__version__ = "0.1.0"
