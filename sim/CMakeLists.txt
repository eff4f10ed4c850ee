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

# Labelled windows of synthesised audio for the sound classifier (links the
# fusion library and OpenCV, so apart from wentwrong_sim).
add_library(wentwrong_sim_sound sound_scenes.cc)
target_link_libraries(wentwrong_sim_sound
  PUBLIC wentwrong_sim wentwrong_fusion
  PRIVATE absl::str_format)
