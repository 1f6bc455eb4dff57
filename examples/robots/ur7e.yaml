# UR7e + Robotiq gripper + one RealSense D4xx (colour + depth), recorded with a teleoperator:
#
#   lerobot-record --config_path=examples/robots/ur7e.yaml --robot.freedrive=true \
#     --teleop.type=affordtraj_ur7e_freedrive --teleop.robot_ip=192.168.1.10 ...
#
# Any field can be overridden on the command line (e.g. --robot.robot_ip=10.0.0.5). Every robot field is
# documented in AffordTrajUR7eConfig (src/lerobot_affordtraj/robots/affordtraj_ur7e/config_affordtraj_ur7e.py).
robot:
  type: affordtraj_ur7e
  id: ur7e_lab
  robot_ip: 192.168.1.10
  control_frequency: 30          # = dataset.fps
  servo_lookahead_time: 0.1
  servo_gain: 300
  max_joint_velocity: 1.0        # rad/s; per-step cap = 1.0 / 30 rad
  # Box the TCP must stay in (robot base frame, metres): set it to your cell.
  workspace_lower: [-0.8, -0.8, 0.02]
  workspace_upper: [0.8, 0.8, 0.9]
  # The teach pendant's active TCP (x y z rx ry rz): a Robotiq 2F-85 tip is about 0.174 m past the flange.
  tcp_offset: [0.0, 0.0, 0.174, 0.0, 0.0, 0.0]
  watchdog_frequency: 10
  use_gripper: true
  gripper_speed: 255
  gripper_force: 100
  gripper_open_raw: 0
  gripper_closed_raw: 230        # the fingers' fully closed reading on your gripper
  cameras:
    front:
      type: affordtraj_realsense   # aligned depth in mm + intrinsics + extrinsics (docs/real_arms.md)
      serial_number_or_name: "123456789012"
      width: 640
      height: 480
      fps: 30
      calibration_path: calib/front.json
  camera_records_root: data/ur7e_demos   # = dataset.root: the cameras' calibration is stored with the dataset
dataset:
  repo_id: local/ur7e_demos
  root: data/ur7e_demos
  single_task: "Open the drawer"
  fps: 30
  episode_time_s: 30
  reset_time_s: 15
  num_episodes: 50
  push_to_hub: false
