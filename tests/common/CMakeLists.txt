ww_test(flags_test flags_test.cc LIBS wentwrong_flags)
