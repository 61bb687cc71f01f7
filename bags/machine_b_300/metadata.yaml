rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 2017999872
  files:
  - duration:
      nanoseconds: 2017999872
    message_count: 5056
    path: machine_b_300.mcap
    starting_time:
      nanoseconds_since_epoch: 1765074559132615936
  message_count: 5056
  relative_file_paths:
  - machine_b_300.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1765074559132615936
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 5046
    topic_metadata:
      name: /rocker/accel
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 10
    topic_metadata:
      name: /camshaft/tacho
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/TimeReference
      type_description_hash: 
        RIHS01_dd66e84cf40bbb5d5a40472e6ecf2675a031334d4c426abdb2ad41801a8efc99
  version: 9
