#include "sim/raw_streams.h"
