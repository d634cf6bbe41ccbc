#include "core/version.hpp"

#include <tomo_commit.h>  // TOMO_GIT_COMMIT, written at build time (cmake/git_commit.cmake)

namespace tomo {

const char* version() { return TOMO_PROJECT_VERSION; }
const char* commit() { return TOMO_GIT_COMMIT; }

}  // namespace tomo
