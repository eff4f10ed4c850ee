#include "sim/audio_synth.h"
