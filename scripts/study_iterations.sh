#!/usr/bin/env bash
# The FDPCG iterations per frame of the MOAO studies (moao_study.sh, wind_error_study.sh,
# steady_state_check.sh) for a case: study_iterations.sh CASE.
# ITERATIONS: a number for every case, or CASE=N pairs, 4 for a case not named
# ["elt_8lgs_narrow=16 elt_8lgs_wide=8": the counts at which twice the iterations move k_SR by
# less than 1% (docs/moao.md, "Steady state")].
set -euo pipefail
ITERATIONS=${ITERATIONS:-"elt_8lgs_narrow=16 elt_8lgs_wide=8"}
case $ITERATIONS in
  *=*) ;;
  *) echo "$ITERATIONS"; exit 0 ;;
esac
for pair in $ITERATIONS; do
  if [ "${pair%%=*}" = "$1" ]; then
    echo "${pair#*=}"
    exit 0
  fi
done
echo 4
