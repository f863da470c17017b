"""Exact distance / collision oracle for one environment's static walls, built on python-fcl.

Each wall segment (x1, y1, x2, y2) is a vertical planar quad from z = -1 to z = 1 (a ``BVHModel`` of
two triangles, zero thickness, so no geometry is added); a query disc is an ``fcl.Sphere(r)``
centred at z = 0. The point of a vertical quad nearest to a point at z = 0 is at z = 0, so the 3-D
sphere-quad distance is exactly the 2-D disc-segment clearance. Every segment is its own collision
object in a ``DynamicAABBTreeCollisionManager`` (the broadphase), and fcl's narrowphase does the
rest. Slow (Python callbacks per candidate pair): for tests, not for the step loop.
"""

from __future__ import annotations

import fcl
import numpy as np

__all__ = ["StaticOracle"]

_TRIS = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


def _quad(x1: float, y1: float, x2: float, y2: float) -> fcl.BVHModel:
    verts = np.array([[x1, y1, -1.0], [x2, y2, -1.0], [x2, y2, 1.0], [x1, y1, 1.0]], dtype=np.float64)
    model = fcl.BVHModel()
    model.beginModel(2, 4)
    model.addSubModel(verts, _TRIS)
    model.endModel()
    return model


class StaticOracle:
    """fcl oracle over the wall segments ``walls [K, 4]`` of one environment.

    ``distance(point, radius)``: signed clearance of the disc to the walls. When the disc does not
    touch any wall this is fcl's distance between the sphere and the walls. fcl's distance is
    unsigned (no value on contact), and its sphere-triangle ``penetration_depth`` is not the depth
    (it under-reports it when the centre projects outside the triangle), so on contact the value is
    fcl's distance from the centre (a zero-radius sphere) to the walls minus the radius: negative,
    and exactly -radius for a centre on a wall. It is 0 for a disc exactly touching a wall.

    ``collides(point, radius)``: fcl's boolean collision test (a disc exactly touching counts).
    """

    def __init__(self, walls) -> None:
        walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        self.walls = walls.copy()
        self._objects = []
        for x1, y1, x2, y2 in walls:
            if x1 == x2 and y1 == y2:
                # a zero-length segment is a point; a degenerate quad has no area and fcl gets its
                # distance wrong, so use a zero-radius sphere at z = 0 (exact: the query is at z = 0)
                obj = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform(np.array([x1, y1, 0.0])))
            else:
                obj = fcl.CollisionObject(_quad(x1, y1, x2, y2), fcl.Transform())
            self._objects.append(obj)
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        if self._objects:
            self._manager.registerObjects(self._objects)
        self._manager.setup()

    def __len__(self) -> int:
        return len(self._objects)

    @staticmethod
    def _disc(point, radius: float) -> fcl.CollisionObject:
        p = np.asarray(point, dtype=np.float64)
        return fcl.CollisionObject(fcl.Sphere(float(radius)), fcl.Transform(np.array([p[0], p[1], 0.0])))

    def collides(self, point, radius: float) -> bool:
        if not self._objects:
            return False
        data = fcl.CollisionData()
        self._manager.collide(self._disc(point, radius), data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)

    def _centre_distance(self, point) -> float:
        ddata = fcl.DistanceData()
        self._manager.distance(self._disc(point, 0.0), ddata, fcl.defaultDistanceCallback)
        return max(0.0, float(ddata.result.min_distance))

    def distance(self, point, radius: float) -> float:
        if not self._objects:
            return float("inf")
        if self.collides(point, radius):
            return self._centre_distance(point) - float(radius)
        ddata = fcl.DistanceData()
        self._manager.distance(self._disc(point, radius), ddata, fcl.defaultDistanceCallback)
        return float(ddata.result.min_distance)
