"""The replay's camera: above and to the side of the scene, just far enough to see it all."""

from __future__ import annotations

from typing import Any

import numpy as np

#: The camera's direction from the scene's centre in the world frame (z up): above and to the
#: side. meshcat's camera frame "rotated" has three.js's y up: (x, y, z) there is (x, -z, y) here.
CAMERA_DIRECTION = np.array([0.35, -0.55, 0.75]) / np.linalg.norm([0.35, -0.55, 0.75])
#: three.js's default vertical field of view (75°) and the narrowest window aspect (width /
#: height) the framing allows for.
FIELD_OF_VIEW, MIN_ASPECT = np.radians(75.0), 1.2


def camera_distance(points: np.ndarray, direction: np.ndarray = CAMERA_DIRECTION) -> float:
    """The smallest distance from the centre of ``points`` (P, 3; their bounding box's centre)
    along ``direction`` at which a perspective camera looking back at the centre sees every
    point, with a 5 % margin (vertical field of view :data:`FIELD_OF_VIEW`, aspect
    :data:`MIN_ASPECT`)."""
    p = points - 0.5 * (points.min(axis=0) + points.max(axis=0))
    up = np.array([0.0, 0.0, 1.0]) - direction[2] * direction
    up /= np.linalg.norm(up)
    right = np.cross(up, direction)
    tan_v = np.tan(0.5 * FIELD_OF_VIEW) / 1.05
    tan_h = MIN_ASPECT * tan_v
    # A point at depth (d - p·u) is in view when |p·up| ≤ tan_v (d - p·u), likewise sideways.
    need = p @ direction + np.maximum(np.abs(p @ up) / tan_v, np.abs(p @ right) / tan_h)
    return float(max(need.max(), 1e-3))


def frame_camera(viewer: Any, root: str, points: np.ndarray, zoom_out: float = 1.0) -> None:
    """Shift the scene's node ``root`` so that the centre of ``points`` (P, 3, world) is at the
    origin (meshcat's camera looks at the origin) and put the camera above and to the side, just
    far enough to see every point (:func:`camera_distance`, times ``zoom_out``)."""
    import meshcat.transformations as tf

    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    viewer[root].set_transform(tf.translation_matrix(-centre))
    distance = zoom_out * camera_distance(points)
    x, y, z = distance * CAMERA_DIRECTION
    viewer["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])
