#include "engine/fusion/sound.h"
