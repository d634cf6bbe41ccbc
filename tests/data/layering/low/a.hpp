// A header of the lower layer that includes the higher one: the layering test refuses it.
#pragma once
#include "high/b.hpp"
