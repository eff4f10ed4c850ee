ww_test(vote_test vote_test.cc LIBS wentwrong_identify_base)
add_subdirectory(lstm)
add_subdirectory(hmm)
add_subdirectory(crf)
