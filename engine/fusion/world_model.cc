#include "engine/fusion/world_model.h"
