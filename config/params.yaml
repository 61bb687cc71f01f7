# ROS parameters of the twin's nodes: ros2 run ked_twin sim_node --ros-args --params-file params.yaml
# /**/: in any namespace (ros2 launch ked_twin ked_twin.launch.py namespace:=/line2/m7)
/**/ked_sim:
  ros__parameters:
    sample_rate_hz: 2000.0
    points_per_cycle: 720
    chunk_s: 0.05
    lead_s: 0.1
    publish_period_s: 0.005
    speed_ramp_rpm_per_s: 200.0
    params_node: ked_params
/**/ked_params:
  ros__parameters:
    camshaft_speed_rpm: 160.0
    flywheel_inertia: 0.0922
/**/ked_comparator:
  ros__parameters:
    points_per_cycle: 720
    warn_nrmse: 0.2
    error_nrmse: 0.5
