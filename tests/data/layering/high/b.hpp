// A header of the higher layer, which may include the lower one.
#pragma once
#include "low/a.hpp"
