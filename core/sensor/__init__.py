"""Push-broom sensor machinery shared by the simulator, the EGSM and the block adjustment.

- :mod:`.camera` — :class:`Camera`, :class:`CCDSegment` (interior orientation, CCD segments).
- :mod:`.frames` — rotation order and the orbital frame.
- :mod:`.pushbroom` — :class:`PushbroomSensor` (collinearity, ground <-> image, lines of sight).
"""

from .camera import Camera, CCDSegment
from .frames import angles_from_matrix, orbital_frame, rotation_matrix
from .pushbroom import HeightSource, PushbroomSensor, intersect_surface, ray_height_intersection

__all__ = [
    "Camera", "CCDSegment", "HeightSource", "PushbroomSensor", "angles_from_matrix",
    "intersect_surface", "orbital_frame", "ray_height_intersection", "rotation_matrix",
]
