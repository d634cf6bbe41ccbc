"""tomo converge's cold-start reference is the converged error of the cold frames themselves:
a cold start run to convergence on one frame ends at that frame's converged error (to the
solver's tolerance), which the mean over all evaluated frames is not.

    python3 converge_reference.py TOMO"""
import json
import subprocess
import sys

tomo = sys.argv[1]
out = subprocess.run([tomo, "converge", "small", "--frames", "3", "--burn-in", "1",
                      "--cold-frames", "1", "--cold-iterations", "600", "--warm-max-fd", "1",
                      "--preconditioners", "fd", "--tolerance", "1e-9", "--threads", "1",
                      "--json", "--quiet"], check=True, capture_output=True, text=True).stdout
j = json.loads(out)
cold = j["fd"]["cold"]
last, reference, mean = cold["error_nm"][-1], j["cold_converged_error_nm"], j["converged_error_nm"]
print(f"cold start after {len(cold['error_nm']) - 1} iterations {last:.6f} nm, the cold frame's "
      f"converged error {reference:.6f} nm, the mean over the frames {mean:.6f} nm")
assert abs(last - reference) <= 1e-4 * reference, "the cold start does not end at its reference"
assert abs(mean - reference) > 1e-3 * reference, "the frames do not differ: the test shows nothing"
# The 1% count is against the cold frames' reference.
to_1pct = cold["iterations_to_1pct"]
assert to_1pct is not None and cold["error_nm"][to_1pct] <= 1.01 * reference
assert to_1pct == 0 or cold["error_nm"][to_1pct - 1] > 1.01 * reference
print("converge reference: passed")
