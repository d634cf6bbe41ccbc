"""tomo reconstruct's memory does not grow with the number of frames: the peak resident memory
of 100,000 frames of the small preset against that of 10,000 (os.wait4 gives each child's).

    python3 replay_memory.py TOMO WORK_DIR"""
import os
import subprocess
import sys

tomo, work = sys.argv[1], sys.argv[2]
os.makedirs(work, exist_ok=True)
slopes = os.path.join(work, "long.fits")
subprocess.run([tomo, "simulate", "small", "--frames", "100000", "--out", slopes, "--quiet"],
               check=True, stdout=subprocess.DEVNULL)


def peak_rss_kib(frames):
    out = os.path.join(work, f"rec_{frames}.fits")
    p = subprocess.Popen([tomo, "reconstruct", "small", "--slopes", slopes, "--out", out,
                          "--frames", str(frames), "--layers-every", "100", "--quiet",
                          "--threads", "1"], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    os.remove(out)
    return usage.ru_maxrss


short, long = peak_rss_kib(10000), peak_rss_kib(100000)
os.remove(slopes)
growth = long - short
print(f"peak resident memory: {short} KiB for 10,000 frames, {long} KiB for 100,000 "
      f"(+{growth} KiB)")
# The latency sample (at most 65,536 values, 0.5 MiB) is the only thing that grows, and it
# stops growing; cfitsio's buffers are a fixed few blocks.
assert growth < 2048, f"memory grew by {growth} KiB over 90,000 more frames"
print("replay memory: bounded")
