"""`make bench`: run every benchmarks/bench_*.py and write their results to benchmarks/results/<name>.json.

python -m benchmarks.run_all            # full
python -m benchmarks.run_all --quick    # small sizes, a smoke run
python -m benchmarks.run_all store eval # only these
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import time
import traceback
from pathlib import Path

from gendgrl import hardware
from gendgrl.utils import atomic_write_json

HERE = Path(__file__).parent


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("names", nargs="*", help="benchmark topics (bench_<topic>.py); default all")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    available = sorted(
        m.name[len("bench_") :] for m in pkgutil.iter_modules([str(HERE)]) if m.name.startswith("bench_")
    )
    unknown = set(args.names) - set(available)
    if unknown:
        raise SystemExit(f"unknown benchmark(s) {sorted(unknown)}; available: {', '.join(available)}")
    failed = []
    for name in args.names or available:
        print(f"\n=== bench_{name} {'(quick)' if args.quick else ''} ===", flush=True)
        start = time.perf_counter()
        try:
            result = importlib.import_module(f"benchmarks.bench_{name}").main(quick=args.quick)
        except Exception:
            traceback.print_exc()
            failed.append(name)
            continue
        # every result file says which machine produced it (CPU model and capabilities, threads, precision)
        result.setdefault("machine", hardware.machine_description())
        atomic_write_json(HERE / "results" / f"{name}{'_quick' if args.quick else ''}.json", result)
        print(f"--- bench_{name}: {time.perf_counter() - start:.0f} s")
    if failed:
        raise SystemExit(f"failed: {', '.join(failed)}")


if __name__ == "__main__":
    main()
