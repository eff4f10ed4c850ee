#include "engine/fusion/proprioception.h"
