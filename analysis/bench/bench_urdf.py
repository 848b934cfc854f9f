"""Benchmark of the URDF checks run before Pinocchio parses a platform's URDF (issue 23).

Prints the time (best / median of N) of :func:`ioext_pin.platforms.urdf.check_urdf_structure` on
a flat URDF of 30k links, on 200 chains of 150 joints (30k links), and the XML parse alone for
scale. Baseline before the linear rewrite: 25 s for the flat 30k links (a list membership test
per joint). Run: ``python analysis/bench/bench_urdf.py [--repeat N] [--links N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from xml.etree import ElementTree

from ioext_pin.platforms.urdf import check_urdf_structure

_INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
             'izz="0.01"/></inertial>')


def _flat(n: int) -> str:
    body = "".join(f'<link name="l{i}"/><joint name="j{i}" type="fixed"><parent link="l0"/>'
                   f'<child link="l{i}"/></joint>' for i in range(1, n))
    return f'<robot name="flat"><link name="l0">{_INERTIAL}</link>{body}</robot>'


def _branches(n: int, length: int = 150) -> str:
    parts = [f'<robot name="b"><link name="r">{_INERTIAL}</link>']
    for b in range(n // length):
        prev = "r"
        for i in range(length):
            parts.append(f'<link name="b{b}_{i}"/><joint name="j{b}_{i}" type="fixed"><parent '
                         f'link="{prev}"/><child link="b{b}_{i}"/></joint>')
            prev = f"b{b}_{i}"
    return "".join(parts) + "</robot>"


def _times(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    out = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return min(out), statistics.median(out)


def main(repeat: int = 5, links: int = 30_000) -> None:
    """Run the benchmark and print one line per figure."""
    for label, text in (("flat", _flat(links)), ("150-deep branches", _branches(links))):
        best, median = _times(lambda: check_urdf_structure(Path("bench.urdf"), text), repeat)
        parse, _ = _times(lambda: ElementTree.fromstring(text), repeat)
        print(f"structure check, {links} links, {label:<18} best {best:6.3f} s  median "
              f"{median:6.3f} s  (XML parse alone {parse:.3f} s; baseline flat: 25 s)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--links", type=int, default=30_000)
    args = parser.parse_args()
    main(args.repeat, args.links)
