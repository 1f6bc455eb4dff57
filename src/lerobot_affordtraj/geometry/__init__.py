"""The bottom layer: rigid transforms, point clouds and the RGB-D camera, with their units explicit.

* `se3`: poses [x y z qw qx qy qz] (metres, unit quaternion wxyz) as torch tensors, and the numpy
  4x4 <-> 7-D conversions.
* `pointcloud`: back-projection and the policy's (N, 6) cloud (workspace crop, FPS), metres.
* `camera`: `PinholeCamera` (K and camera-to-world, validated once), `RGBDView` (one view of the target
  object), depth units (millimetres <-> metres) and object clouds.

It imports nothing else of this package, so perception, affordance, sim and real all build on it.
"""
