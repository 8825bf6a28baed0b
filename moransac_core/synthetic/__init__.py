"""
Seeded synthetic tabletop clutter: scene layout, Open3D ray casting, a D435-like sensor model.

Frame ``index`` of series ``seed`` comes from ``np.random.default_rng([seed, index])`` only, so
``generate_frame(seed, index)`` always returns the same arrays. In a series (the default
``SyntheticConfig.kind = 'series'``) even indices are dense clutter of small objects seen
from close and odd indices are mixed, sparse or rows scenes, so half of any series is dense.
Scene kinds are described in ``kinds.py``.

The scene (``Scene``: objects with kind, size, pose ``T_world_obj``, colour, texture, object
id and segment labels) is kept apart from rendering: ``render_frame(scene, T_world_cam, K,
rng, config)`` draws it from any camera, and ``Scene.without(object_id)`` removes an object
while every other id and label stays the same.

Ground-truth conventions (arrays of the returned ``Frame``):

``labels`` (H, W) int32, one label per surface segment, fixed per scene (not renumbered per
    frame, so the same surface keeps its label from every camera):

    * every box face, each cylinder cap, the mug's inner bottom, the table top (and each
      table side), the floor and the wall is a planar segment with a label in
      ``1 .. CURVED_LABEL_OFFSET``;
    * the curved side of a cylinder, the whole bowl (outer shell, rim, inner shell) and the
      whole mug body (outer and inner wall, rim, handle) are each one curved segment with a
      label above ``CURVED_LABEL_OFFSET`` (``is_curved_label``);
    * boxes of a row have equal heights, so their tops are coplanar, yet each top has its own
      label;
    * 0 where the ray hit nothing, -1 (ignore) at flying pixels, whose depth lies between two
      surfaces;
    * pixels made invalid by the sensor model (holes: depth 0) keep the label of the surface
      the ray hit; metrics must skip invalid depth.

``objects`` (H, W) int32: 1.. for movable objects, 0 for the table, floor, wall and no hit;
    holes and flying pixels keep the object id of the surface hit.
``normals`` (H, W, 3) float32: exact unit surface normals in the camera optical frame
    (x right, y down, z forward), turned towards the camera; interpolated smoothly on curved
    segments; 0 where nothing was hit. Holes keep their normal.
``depth_m`` (H, W) float32 metres along the optical axis, 0 = invalid. With
    ``sensor_noise=False`` it is the exact ray-cast depth; otherwise it has axial noise
    ``sigma(z) = 1 mm + 1.9 mm/m^2 * max(z - 0.4 m, 0)^2`` (plus an incidence term and a
    spatially correlated share), holes at grazing incidence, at depth edges and in the
    stereo shadow, flying pixels at depth edges, speckle holes, and 1 mm quantization.
``K`` the D435-like pinhole matrix (fx = fy = 615, cx = 320, cy = 240 for 640 x 480); pixel
    (u, v) back-projects as in ``moransac_core.geometry.cloud.backproject``.

World frame: z up, table top at z = 0. Open3D is imported only when a frame is rendered.
"""

from moransac_core.synthetic.camera import intrinsics, sample_camera_pose
from moransac_core.synthetic.config import CONFIG_KINDS, SCENE_KINDS, SyntheticConfig
from moransac_core.synthetic.generate import (
    frame_name,
    generate_frame,
    series_scene,
    write_synthetic,
)
from moransac_core.synthetic.objects import (
    CURVED_LABEL_OFFSET,
    SceneObject,
    Segment,
    Texture,
    is_curved_label,
)
from moransac_core.synthetic.render import render_frame
from moransac_core.synthetic.scene import Scene, generate_scene

__all__ = [
    'CONFIG_KINDS',
    'CURVED_LABEL_OFFSET',
    'SCENE_KINDS',
    'Scene',
    'SceneObject',
    'Segment',
    'SyntheticConfig',
    'Texture',
    'frame_name',
    'generate_frame',
    'generate_scene',
    'intrinsics',
    'is_curved_label',
    'render_frame',
    'sample_camera_pose',
    'series_scene',
    'write_synthetic',
]
