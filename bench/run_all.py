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


def _sections(text: str) -> dict[str, str]:
    """Sections of a previous results.md by bench name: a ``## `` heading naming
    ``<name>.py`` starts a bench's part; headings that name none continue the previous one."""
    out: dict[str, str] = {}
    cur = None
    for chunk in text.split("\n## ")[1:]:
        head = chunk.splitlines()[0]
        for name in BENCHES:
            if f"{name}.py" in head:
                cur = name
        if cur is not None:
            out[cur] = out.get(cur, "") + "## " + chunk.rstrip() + "\n\n"
    return out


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
    out = HERE / "results.md"
    # a partial run (names given) replaces only its own sections; the others are kept
    kept = _sections(out.read_text()) if out.exists() and sys.argv[1:] else {}
    fresh = {}
    for name in only:
        fresh[name] = _load(name).run().strip() + "\n"
    for name in BENCHES:
        if name in fresh:
            parts.append(fresh[name])
        elif name in kept:
            parts.append(kept[name])
    out.write_text("\n".join(parts))
    print("\n".join(fresh.values()))
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
