"""Draws the latency histograms of one bench/latency.sh run into one PNG and prints the summary.
Usage: python bench/plot_latency.py DIR PERIOD_US OVERRUNS OUT_PNG"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def histogram(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(µs, count) of a two-column histogram (cyclictest's, or loop_figures' CSV)."""
    us, counts = [], []
    for line in path.read_text().splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) >= 2 and parts[0].isdigit():
            us.append(int(parts[0]))
            counts.append(int(parts[1]))
    return np.array(us), np.array(counts)


def quantile(us: np.ndarray, counts: np.ndarray, q: float) -> float:
    cumulative = np.cumsum(counts)
    return float(us[np.searchsorted(cumulative, q * cumulative[-1])])


def main() -> None:
    folder, period_us, overruns, out = Path(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    rust = np.loadtxt(folder / "rust_setpoint_latency_us.csv", ndmin=1)
    python = np.loadtxt(folder / "python_setpoint_latency_us.csv", ndmin=1)
    loop_us, loop_counts = histogram(folder / "loop_wake_latency_hist.csv")
    cyc_us, cyc_counts = histogram(folder / "cyclictest.txt")
    late = int(cyc_counts[cyc_us >= period_us].sum())
    loop_late = int(loop_counts[loop_us >= period_us].sum())
    rows = [
        ("setpoint → loop, Rust client", np.percentile(rust, 50), np.percentile(rust, 99), None, rust.max(), len(rust)),
        ("setpoint → loop, Python client", np.percentile(python, 50), np.percentile(python, 99), None, python.max(), len(python)),
        ("loop wake-up latency", quantile(loop_us, loop_counts, 0.5), quantile(loop_us, loop_counts, 0.99),
         quantile(loop_us, loop_counts, 0.999), loop_us.max(), int(loop_counts.sum())),
        ("cyclictest (other CPU)", quantile(cyc_us, cyc_counts, 0.5), quantile(cyc_us, cyc_counts, 0.99),
         quantile(cyc_us, cyc_counts, 0.999), cyc_us[cyc_counts > 0].max(), int(cyc_counts.sum())),
    ]
    print("| | p50 µs | p99 µs | p99.9 µs | max µs | samples |")
    print("|---|---|---|---|---|---|")
    for name, p50, p99, p999, top, n in rows:
        print(f"| {name} | {p50:.0f} | {p99:.0f} | {'' if p999 is None else f'{p999:.0f}'} | {top:.0f} | {n} |")
    print(
        f"wake-ups later than one period: loop {loop_late}, cyclictest {late}; "
        f"periods the loop skipped (overruns): {overruns}"
    )

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 8))
    bins = np.arange(0, max(rust.max(), python.max(), 2 * period_us) + 10, 10)
    top.hist(rust, bins=bins, alpha=0.6, label=f"Rust client ({len(rust)})")
    top.hist(python, bins=bins, alpha=0.6, label=f"Python client ({len(python)})")
    top.axvline(period_us, color="k", linestyle="--", label="one period")
    top.set_xlabel("setpoint sent → first loop cycle acting on it, µs")
    top.set_ylabel("setpoints")
    top.legend()
    for us, counts, label in (
        (loop_us, loop_counts, "fingerd loop wake-up"),
        (cyc_us, cyc_counts, "cyclictest, same period, other CPU"),
    ):
        dense = np.zeros(int(us.max()) + 1)
        dense[us] = counts
        bottom.plot(np.arange(len(dense)), dense, drawstyle="steps-mid", label=label)
    bottom.set_yscale("log")
    bottom.set_xlim(0, max(50, quantile(loop_us, loop_counts, 0.9999) * 1.5))
    bottom.set_xlabel("wake-up latency, µs")
    bottom.set_ylabel("cycles")
    bottom.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=100)


if __name__ == "__main__":
    main()
