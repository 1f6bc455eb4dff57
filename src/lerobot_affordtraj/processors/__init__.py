"""Every processor step of the package, one module each (registered with LeRobot's ProcessorStepRegistry
when imported): `affordtraj_anchor` (contact point and target frame per episode),
`affordtraj_geometry_normalizer` (one similarity transform for all xyz), `affordtraj_rgbd_perception`
(rollout: RGB-D frame -> cloud + pose).
`processor_affordtraj.make_affordtraj_pre_post_processors` assembles them.
"""
