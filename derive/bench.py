"""``python -m derive.bench``: time ``make derive`` from scratch (a fresh interpreter each run).

Each run is ``python -m derive --out TMP`` in a new process, so SymPy's import and every
stage count; the figure in the README is the median of the runs printed here.
"""

import platform
import statistics
import subprocess
import sys
import tempfile
import time

from .emit.common import ROOT


def main(runs=5):
    times = []
    for i in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "derive", "--out", tmp], cwd=ROOT, check=True,
                           stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - t0)
        print(f"run {i + 1}: {times[-1]:.2f} s", flush=True)
    print(f"make derive from scratch: median {statistics.median(times):.2f} s, "
          f"min {min(times):.2f} s over {runs} runs ({platform.processor() or platform.machine()}, "
          f"{platform.python_implementation()} {platform.python_version()})")


if __name__ == "__main__":
    main()
