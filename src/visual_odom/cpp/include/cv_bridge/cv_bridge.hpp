// Jazzy spells it cv_bridge/cv_bridge.hpp; older distributions .h: both work.
#include "cv_bridge/cv_bridge.h"
