rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 3415200000
  files:
  - duration:
      nanoseconds: 3415200000
    message_count: 8548
    path: nominal_160.mcap
    starting_time:
      nanoseconds_since_epoch: 1765058127601777920
  message_count: 8548
  relative_file_paths:
  - nominal_160.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 1765058127601777920
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 8539
    topic_metadata:
      name: /rocker/accel
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: best_effort
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 9
    topic_metadata:
      name: /camshaft/tacho
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: best_effort
      serialization_format: cdr
      type: sensor_msgs/msg/TimeReference
      type_description_hash: 
        RIHS01_dd66e84cf40bbb5d5a40472e6ecf2675a031334d4c426abdb2ad41801a8efc99
  version: 9
