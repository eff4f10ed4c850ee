#include "engine/fusion/raw_fusion.h"
