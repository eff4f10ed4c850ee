#include "engine/data/raw_stream.h"
