// Provenance: the project's version (project() in CMakeLists.txt) and the git commit the build
// was made from, with "-dirty" when tracked files had uncommitted changes ("unknown" outside a
// git checkout; cmake/git_commit.cmake, at every build). Every output of the tools carries both.
#pragma once

namespace tomo {

const char* version();
const char* commit();

}  // namespace tomo
