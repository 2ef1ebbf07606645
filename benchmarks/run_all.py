"""Run every benchmark script in turn (``make bench``); each prints its table
and the ones that keep a section of benchmarks/README.md rewrite it.

    python benchmarks/run_all.py [--only info,engine,...]

Benchmarks time things on a shared 2-core machine: compare figures only
within one run (ratios against a peer measured in the same run).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"

#: name -> argument list (the scripts that own a README section are told to update it)
SCRIPTS = {
    "info": ["bench_info.py", "--generator", "structured", "--readme", str(README)],
    "analysis": ["bench_analysis.py"],
    "collapse": ["bench_collapse.py"],
    "engine": ["bench_engine.py", "--readme"],
    "surface": ["bench_surface.py"],
    "compare_volume": ["compare_volume.py"],
    "multigrid": ["multigrid.py"],
    "scaling": ["scaling.py"],
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(SCRIPTS))
    a = ap.parse_args(argv)
    failed = []
    for name in a.only.split(","):
        args = SCRIPTS[name]
        print(f"\n===== {name}: {' '.join(args)}", flush=True)
        r = subprocess.run([sys.executable, str(HERE / args[0]), *args[1:]])
        if r.returncode:
            failed.append(name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
