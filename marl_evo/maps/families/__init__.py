"""The built-in map families; importing this package registers them.

rooms (the paper's room and corridor generator), empty, forest, campus and irregular.
"""

from marl_evo.maps.families import rooms, simple  # noqa: F401  (registration side effects)
