rosbag2_bagfile_information:
  compression_format: zstd
  compression_mode: message
  custom_data:
    ddr_replay.scenario: '{"controller": "intelligent", "controller_params": {"I_z":
      0.5, "L": 0.287, "R": 0.035, "centres_omega": [-1.0, -0.5, -0.25, 0.25, 0.5,
      1.0], "centres_v": [-1.0, -0.5, -0.25, 0.25, 0.5, 1.0], "conversion": "measured",
      "d": 0.0, "eta_omega": 0.8, "eta_v": 0.8, "k1": 0.5, "k2": 1.0, "k3": 1.5, "lambda_omega":
      1.0, "lambda_v": 1.0, "m": 2.5, "max_speed": 0.46, "max_yaw_rate": 1.9, "preset":
      "create3", "rate_hz": 20.0, "rbf_input": "v", "vr_dot": "backward", "w0_omega":
      [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "w0_v": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "wheel_base":
      0.233, "widths_omega": [0.3, 0.2, 0.1, 0.1, 0.2, 0.3], "widths_v": [0.3, 0.2,
      0.1, 0.1, 0.2, 0.3]}, "controller_start_ns": 1767225601000000000, "duration_s":
      50.0, "ekf": "preset paper", "eta": 0.8, "floor": "smooth", "floor_params":
      {"bump_height": 0.0, "bump_length": 0.02, "bump_spacing": 0.3, "name": "smooth",
      "rolling": 0.015, "slip": 0.0, "uneven": 0.0, "uneven_yaw": 0.0, "viscous":
      0.04, "yaw_coulomb": 0.02, "yaw_viscous": 0.04}, "generator": "ddr-replay 0.1.0
      simulate", "preset": "create3", "reference": {"cx": 0.0, "cy": 0.5, "kind":
      "circle", "omega": 0.5, "phase": -1.5707963267948966, "r": 0.5, "t0_ns": 1767225601000000000},
      "robot": {"actuator_delay": 0.02, "cmd_timeout": 0.5, "inertia": 0.05, "mass":
      2.3, "max_speed": 0.46, "max_wheel_accel": 0.9, "name": "create3", "speed_bandwidth":
      30.0, "ticks_per_rev": 508.8, "torque_limit": 0.25, "wheel_base": 0.233, "wheel_radius":
      0.03575}, "room": {"boxes": [[2.6, 3.2, 1.2, 0.7, 0.0], [-2.4, -1.5, 0.8, 0.5,
      0.0], [2.4, -1.2, 0.3, 0.3, 0.0], [-1.8, 3.3, 0.5, 0.5, 0.6], [3.1, 1.0, 0.4,
      1.0, 0.0]], "name": "lab", "walls": [[-3.0, -2.0, 3.5, -2.0], [3.5, -2.0, 3.5,
      4.0], [3.5, 4.0, -3.0, 4.0], [-3.0, 4.0, -3.0, 1.8], [-3.0, 0.9, -3.0, -2.0],
      [-3.0, 1.8, -3.6, 1.8], [-3.6, 1.8, -3.6, 0.9], [-3.6, 0.9, -3.0, 0.9]]}, "seed":
      11, "sensor_models": {"errors": {"slip_per_speed": 0.01, "slip_per_turn": 0.02,
      "slip_tau_s": 5.0, "slip_wander": 0.3, "vo_scale_std": 0.015, "vo_scale_tau_s":
      20.0, "vo_turn_noise": 0.003, "vo_turn_scale": -0.01, "wheel_scale": 0.008},
      "lidar": {"angle_min": -3.141592653589793, "beams": 360, "dropout": 0.015, "frame_id":
      "laser_frame", "intensities": false, "mount": [0.05, 0.0, 0.0], "noise_std":
      0.01, "quantum": 0.00390625, "range_max": 12.0, "range_min": 0.15, "rate_hz":
      7.7, "upside_down": false}, "lidar_height": 0.15, "scan_odometry": {"dense_points":
      150, "deskew": false, "initial_sigma": 0.3, "map_scans": 1, "max_gap_s": 2.0,
      "max_iterations": 12, "max_range": 12.0, "min_inliers": 20, "min_motion": 0.01,
      "min_points": 30, "min_sigma": null, "points_per_voxel": 1, "source_voxel_factor":
      1.5, "voxel": null}}, "sensor_suite": "realistic", "topics": {"cmd_vel": "/cmd_vel",
      "ground_truth": "/ground_truth", "imu": "/imu", "lidar_odom": "/odom_rf2o",
      "scan": "/scan", "visual_odom": "/visual_odom", "wheel_odom": "/odom"}, "vo_failures":
      []}'
  duration:
    nanoseconds: 51060000000
  files:
  - duration:
      nanoseconds: 51060000000
    message_count: 17094
    path: create3_intelligent_smooth.db3
    starting_time:
      nanoseconds_since_epoch: 1767225600000000000
  message_count: 17094
  relative_file_paths:
  - create3_intelligent_smooth.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /tf_static
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 1021
    topic_metadata:
      name: /ground_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 5101
    topic_metadata:
      name: /imu
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 3188
    topic_metadata:
      name: /wheel_vels
      offered_qos_profiles: []
      serialization_format: cdr
      type: irobot_create_msgs/msg/WheelVels
      type_description_hash: 
        RIHS01_b677dd868527dd36c5fd00bfadd3f0eb695d0f0a640f9a2e90d4327c93e1a204
  - message_count: 3188
    topic_metadata:
      name: /wheel_ticks
      offered_qos_profiles: []
      serialization_format: cdr
      type: irobot_create_msgs/msg/WheelTicks
      type_description_hash: 
        RIHS01_6a141b670f39bb473228f5747bdf0919f22a5039786a015c2b44f0f9446ba2b8
  - message_count: 1021
    topic_metadata:
      name: /odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 1021
    topic_metadata:
      name: /tf
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 766
    topic_metadata:
      name: /visual_odom
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 393
    topic_metadata:
      name: /scan
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/LaserScan
      type_description_hash: 
        RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828
  - message_count: 393
    topic_metadata:
      name: /odom_rf2o
      offered_qos_profiles: []
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 1001
    topic_metadata:
      name: /cmd_vel
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/Twist
      type_description_hash: 
        RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a
  version: 9
