// engine/detect/detector.cc: to come.
