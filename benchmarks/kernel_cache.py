"""What a Warp kernel cache holds: the modules compiled into it and their compile time, by family.

The cold test run's compile (docs/performance.md, "The tests") is read off the
cache it filled: each module is a folder ``wp_<name>_<hash>`` holding the generated source (``.cpp``)
and the object file (``.o``); the object's modification time minus the source's is the module's
compile time [s] (wall-clock: on a loaded machine it grows with the load; the module count does
not). Families are the names without their hashes (``wp_step_rk4``: every scene's RK4 step module).

    WARP_CACHE_PATH=$(mktemp -d) pytest -q       # a cold run, into an empty cache
    python benchmarks/kernel_cache.py CACHE [--top 40]
"""

from __future__ import annotations

import argparse
import collections
import glob
import os
import re


def modules(cache: str) -> list[tuple[str, float]]:
    """(family, compile seconds) of every compiled CPU module under ``cache`` (any Warp version folder)."""
    rows = []
    for folder in glob.glob(os.path.join(cache, "*", "wp_*")) + glob.glob(os.path.join(cache, "wp_*")):
        sources, objects = glob.glob(os.path.join(folder, "*.cpp")), glob.glob(os.path.join(folder, "*.o"))
        if not sources or not objects:
            continue
        seconds = os.path.getmtime(objects[0]) - os.path.getmtime(sources[0])
        name = os.path.basename(folder)
        family = re.sub(r"(_[0-9a-f]{7,12})+(_\d+)?$", "", name)
        rows.append((family, seconds))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cache", help="the Warp kernel cache folder (WARP_CACHE_PATH)")
    parser.add_argument("--top", type=int, default=40, help="families listed, most compile time first")
    args = parser.parse_args()
    rows = modules(args.cache)
    print(f"{len(rows)} modules, {sum(s for _, s in rows):.0f} s of compile")
    families = collections.defaultdict(lambda: [0, 0.0])
    for family, seconds in rows:
        families[family][0] += 1
        families[family][1] += seconds
    print(f"{'seconds':>8} {'modules':>7}  family")
    for family, (count, seconds) in sorted(families.items(), key=lambda kv: -kv[1][1])[:args.top]:
        print(f"{seconds:8.1f} {count:7d}  {family}")


if __name__ == "__main__":
    main()
