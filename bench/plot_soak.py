"""The soak's plot: the daemon's RSS (and its heap and shared memory), fds, threads and iceoryx2 files, and its overruns, dropped
telemetry and refusals, against time. Usage: python bench/plot_soak.py SOAK_CSV EXITS_CSV OUT_PNG"""

from __future__ import annotations

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> None:
    rows = list(csv.DictReader(open(sys.argv[1])))
    exits = list(csv.DictReader(open(sys.argv[2])))
    t_min = [float(r["t_s"]) / 60 for r in rows]
    column = lambda name: [float(r[name]) for r in rows]  # noqa: E731
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    axes[0][0].plot(t_min, [v / 1024 for v in column("rss_kb")], marker=".", label="RSS")
    if "rss_anon_kb" in rows[0]:
        axes[0][0].plot(t_min, [v / 1024 for v in column("rss_anon_kb")], marker=".", label="of it heap")
        axes[0][0].plot(t_min, [v / 1024 for v in column("rss_shmem_kb")], marker=".", label="of it shared memory")
    axes[0][0].legend()
    axes[0][0].set_ylabel("fingerd memory, MB")
    axes[0][1].plot(t_min, column("fds"), marker=".", label="open fds")
    axes[0][1].plot(t_min, column("threads"), marker=".", label="threads")
    axes[0][1].legend()
    axes[1][0].plot(t_min, column("iceoryx2_files"), marker=".")
    axes[1][0].set_ylabel("iceoryx2 files of the instance")
    for name in ["overruns", "telemetry_dropped", "setpoints_refused"]:
        axes[1][1].plot(t_min, column(name), marker=".", label=name)
    axes[1][1].legend()
    axes[1][1].set_ylabel("count since start")
    for ax in axes[1]:
        ax.set_xlabel("time, min")
    killed = sum(e["killed"] == "1" for e in exits)
    fig.suptitle(f"fingerd soak: {len(exits)} churn clients ({killed} SIGKILLed), one streaming, two subscribers")
    fig.tight_layout()
    fig.savefig(sys.argv[3], dpi=90)


if __name__ == "__main__":
    main()
