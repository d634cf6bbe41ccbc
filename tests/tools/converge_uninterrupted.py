"""tomo converge's transient against the run left uninterrupted: the start and update runs are
compared, frame by frame, with a run of the same reconstructor on the right model that started
--transient-lead frames earlier in the same telemetry.

    python3 converge_uninterrupted.py TOMO"""
import json
import subprocess
import sys

tomo = sys.argv[1]
frames = 60  # --transient-frames: the update is at frame 60


def converge(lead):
    out = subprocess.run([tomo, "converge", "small", "--frames", "2", "--burn-in", "1",
                          "--cold-frames", "1", "--cold-iterations", "3", "--warm-max-fd", "1",
                          "--preconditioners", "fd", "--transient-frames", str(frames),
                          "--transient-every", "2", "--transient-window", "3",
                          "--transient-lead", str(lead), "--threads", "1", "--json", "--quiet"],
                         check=True, capture_output=True, text=True).stdout
    t = json.loads(out)["fd"]["transient"]
    assert t["lead_frames"] == lead, t["lead_frames"]
    return t["start"], t["update"]


# No lead: the start run is the uninterrupted run, frame for frame and bit for bit.
start, update = converge(0)
assert start["error_nm"] == start["uninterrupted_error_nm"], "the same run differs from itself"
assert all(d == 0 for d in start["distance_to_uninterrupted_nm"])
assert start["frames_to_1pct_uninterrupted"] == start["frames"][0]
assert update["distance_to_uninterrupted_nm"][0] > 0, "the update run's wrong winds left no mark"

# A lead of 80 frames: the cold start is far from the run that has been going, and closes in.
start, update = converge(80)
d = start["distance_to_uninterrupted_nm"]
print(f"start: distance to the uninterrupted run {d[0]:.2f} nm at frame {start['frames'][0]}, "
      f"{d[-1]:.2f} nm at frame {start['frames'][-1]}; frames_to_1pct_uninterrupted "
      f"{start['frames_to_1pct_uninterrupted']}")
assert d[-1] < 0.2 * d[0], "the cold start does not approach the uninterrupted run"
assert d[0] > 0.1 * start["uninterrupted_error_nm"][0], \
    "a cold start is where a run 80 frames old is: the test shows nothing"
# Both runs are compared with the same uninterrupted run, and the update run's frames count
# from the update: its reference at frame f is the start run's at frame f + 60.
by_frame = dict(zip(start["frames"], start["uninterrupted_error_nm"]))
for f, u in zip(update["frames"], update["uninterrupted_error_nm"]):
    assert by_frame[f + frames] == u, (f, u, by_frame[f + frames])
du = update["distance_to_uninterrupted_nm"]
assert du[-1] < 0.2 * du[0], "the update run does not approach the uninterrupted run"
for r in (start, update):
    assert r["frames_to_1pct_uninterrupted"] is not None, "no run came within 1% of the other"
# The runs, the uninterrupted run and the converged references see the same frames (the runs
# start 80 frames into the telemetry): over the second half their errors against the true
# phase agree within 30%, where a frame from another time of the telemetry would be off by
# the turbulence itself.
def pooled(r, key):
    h = len(r["frames"]) // 2
    return sum(e * e for e in r[key][h:]) ** 0.5
for r in (start, update):
    for key in ("error_nm", "uninterrupted_error_nm"):
        ratio = pooled(r, key) / pooled(r, "converged_error_nm")
        assert 0.7 < ratio < 1.3, (key, ratio)
# The 1% test against the uninterrupted run, recomputed from the arrays (windows of 3).
def settled(r, ref):
    at = None
    for f in range(len(r["frames"]) - 3, -1, -1):
        we = sum(e * e for e in r["error_nm"][f:f + 3])
        wr = sum(e * e for e in r[ref][f:f + 3])
        if not we ** 0.5 <= 1.01 * wr ** 0.5:
            break
        at = r["frames"][f]
    return at
for r in (start, update):
    assert settled(r, "uninterrupted_error_nm") == r["frames_to_1pct_uninterrupted"], \
        (settled(r, "uninterrupted_error_nm"), r["frames_to_1pct_uninterrupted"])
    assert settled(r, "converged_error_nm") == r["frames_to_1pct"]
print("converge uninterrupted: passed")
