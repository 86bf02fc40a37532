# robot_localization's EKF for mousepose (launch/mousepose.launch.py use_ekf:=true): fuse the
# mice's body velocities (vx, vy, vyaw; lateral slip included), not their pose, which is dead
# reckoning (README "ROS 2"). The twist covariance mousepose publishes is never 0 (a floor from
# the counts' quantisation, also while standing still), so the EKF can take it as it is.
ekf_filter_node:
  ros__parameters:
    frequency: 50.0
    two_d_mode: true            # planar sensor: z, roll, pitch are not measured
    publish_tf: true            # the EKF owns odom -> base_link: the launch file sets the node's publish_tf false
    world_frame: odom
    odom_frame: odom
    base_link_frame: base_link
    odom0: odom                 # mousepose's odom_topic (relative: the same namespace)
    odom0_config: [false, false, false,  false, false, false,   # x y z, roll pitch yaw
                   true,  true,  false,  false, false, true,    # vx vy vz, vroll vpitch vyaw
                   false, false, false]                         # ax ay az
    odom0_differential: false   # velocities are not integrated twice
    odom0_queue_size: 10
