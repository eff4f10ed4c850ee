# Tests of engine/fusion.
