ww_test(dataset_test dataset_test.cc LIBS wentwrong_data)
ww_test(csv_import_test csv_import_test.cc LIBS wentwrong_data)
ww_test(fast_json_test fast_json_test.cc LIBS wentwrong_data)
ww_test(raw_stream_test raw_stream_test.cc LIBS wentwrong_data)
