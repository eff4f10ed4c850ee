# The episode simulator: world and physics, actions, scenarios and
# interventions, sensor models, episodes and data sets.
add_library(wentwrong_sim
  random.cc
  world.cc
  actions.cc
  sensors.cc
  scenario.cc
  episode.cc
  simulator.cc
  audio_synth.cc
  raw_streams.cc)
target_link_libraries(wentwrong_sim
  PUBLIC wentwrong_core wentwrong_proto absl::status absl::statusor
  PRIVATE absl::strings absl::str_format Threads::Threads)
