#include "core/version.hpp"

namespace tomo {

const char* version() { return TOMO_PROJECT_VERSION; }
const char* commit() { return TOMO_GIT_COMMIT; }

}  // namespace tomo
