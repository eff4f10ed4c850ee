// engine/detect/detector_train.cc: to come.
