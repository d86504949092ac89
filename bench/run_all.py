"""Run every benchmark and write bench/results.md (summarised in the README)."""

from __future__ import annotations

import datetime
import importlib.util
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ["bench_rpc", "bench_adjustment", "bench_egsm", "bench_ortho", "bench_matching",
           "bench_realblocks"]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> int:
    from osgeo import gdal

    parts = [
        "# egsm benchmark results",
        "",
        f"Run {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC on "
        f"{platform.machine()} ({platform.processor() or 'cpu'}), "
        f"Python {platform.python_version()}, "
        f"GDAL {gdal.__version__}. Reproduce: `make bench`.",
        "",
    ]
    only = sys.argv[1:] or BENCHES
    for name in only:
        parts.append(_load(name).run())
    out = HERE / "results.md"
    out.write_text("\n".join(parts))
    print("\n".join(parts))
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
