# @package _global_
# Recorded Baxter pick-and-place logs, as the kitting comparison recorded them: one ROS 1
# bag per execution, the bags of successful executions in a folder `success`, the others
# in `failed`. Copy this file into your own config folder's experiment/ (or use this one):
#
#   python -m framework --config-dir docs/examples experiment=baxter_kitting_bags dataset.path=/data/kitting
#
# Topics (rename to your recording's):
#   /robot/limb/right/endpoint_state  baxter_core_msgs/EndpointState: pose, twist, wrench of the
#                                     end point (the bag stores the type's definition: no ROS
#                                     package is needed to read it)
#   /robotiq_ft_wrench                geometry_msgs/WrenchStamped: the wrist F/T sensor
defaults:
  - override /dataset: recorded
  - override /feature: kitting_multimodal
  - override /detector: lstm_vae

dataset:
  path: ???                       # the folder holding success/ and failed/
  format: rosbag
  topics:
    /robot/limb/right/endpoint_state: {pose_B_E: pose, twist_B: twist}   # any message: signal -> field path
    /robotiq_ft_wrench: ft_E      # a WrenchStamped: force then torque
  stamp: header                   # receive: the bag's record times, where the driver leaves headers empty
  label_map:                      # over the bag's path relative to dataset.path (label_from: path)
    "^success/": success
    "^failed/": failure

feature:
  modalities: [wrench, velocity]  # the bags carry no tactile pads
  norms: true
