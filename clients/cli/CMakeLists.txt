
add_executable(wentwrong
  main.cc
  simulate_command.cc
  import_csv_command.cc
  train_command.cc
  train_steps.cc
  eval_command.cc
  detector_flags.cc
  sound_training.cc
  replay_command.cc
  replay_failover.cc
  channel_flags.cc
  raw_agreement.cc
  load_command.cc
  export_command.cc
  promote_command.cc
  promote_eval.cc)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(wentwrong PRIVATE
  wentwrong_flags wentwrong_sim wentwrong_data wentwrong_features
  wentwrong_engines wentwrong_model wentwrong_train wentwrong_eval
  wentwrong_client wentwrong_detect wentwrong_session wentwrong_sim_sound
  wentwrong_store_export nlohmann_json::nlohmann_json)
# The rosbag commands, when clients/ros found ROS 1 (docs/ros.md).
if(TARGET wentwrong_ros_import)
  target_sources(wentwrong PRIVATE rosbag_commands.cc)
  target_link_libraries(wentwrong PRIVATE wentwrong_ros_import)
  target_compile_definitions(wentwrong PRIVATE WENTWRONG_WITH_ROS)
endif()
