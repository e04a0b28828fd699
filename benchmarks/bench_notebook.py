"""Benchmark: examples/quickstart.ipynb from top to bottom (nbclient, its own kernel, in a
temporary folder), as the docs' quickstart page runs it; prints the wall time of each repeat.

    python benchmarks/bench_notebook.py [--repeat 3]

Target (issue 26): under 2 minutes on the 2-core machine (measured 18 s in December 2026). The test suite only
checks that it runs (tests/test_notebook.py); its time is this script's figure.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import nbclient
import nbformat

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    times = []
    for i in range(args.repeat):
        notebook = nbformat.read(NOTEBOOK, as_version=4)
        with tempfile.TemporaryDirectory(prefix="cosim-bench-notebook-") as folder:
            started = time.perf_counter()
            nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                                    resources={"metadata": {"path": folder}}).execute()
            times.append(time.perf_counter() - started)
        print(f"run {i + 1}: {times[-1]:.1f} s", flush=True)
    print(f"quickstart notebook: best {min(times):.1f} s, median {statistics.median(times):.1f} s "
          f"(target < 120 s)")


if __name__ == "__main__":
    main()
