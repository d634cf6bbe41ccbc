// Provenance: the project's version (project() in CMakeLists.txt) and the git commit the build
// was configured from ("unknown" outside a git checkout; a commit made since re-runs the
// configuration, so the two agree after a build). Every output of the tools carries both.
#pragma once

namespace tomo {

const char* version();
const char* commit();

}  // namespace tomo
