#!/usr/bin/env bash
# Prints the Python interpreter the scripts run plot.py with: the first python3 on the path
# that has matplotlib and astropy, else the system's (Debian's python3-* packages serve
# /usr/bin/python3; a pyenv or conda python3 first on the path may lack them), as the build
# picks its Python (python/CMakeLists.txt).
set -euo pipefail
for candidate in "$(command -v python3 || true)" /usr/bin/python3; do
  if [ -n "$candidate" ] && "$candidate" -c "import matplotlib, astropy" 2>/dev/null; then
    echo "$candidate"
    exit 0
  fi
done
echo "python.sh: no python3 with matplotlib and astropy (scripts/setup.sh installs them)" >&2
exit 1
