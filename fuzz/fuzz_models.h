// The model set the fuzz targets that need one serve: the shipped
// models/default, found under $WENTWRONG_SOURCE_DIR (make fuzz sets it) or
// else the source folder this build was configured from. Loaded once per
// process; a model set that does not load ends the process with a message
// (a fuzz run without models would test nothing).
#pragma once

#include <memory>

#include "service/serving_models.h"

namespace wentwrong::fuzz {

// The shipped default model set, loaded on first use. Thread-safe.
std::shared_ptr<const service::ServingModelSet> ShippedModels();

}  // namespace wentwrong::fuzz
