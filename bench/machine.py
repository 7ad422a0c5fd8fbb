"""What the benches print about the machine they ran on (shared by the bench scripts)."""

from __future__ import annotations

import os


def load_average() -> str:
    """The load averages (1, 5, 15 min) and the CPU count, as ``uptime`` shows them."""
    if not hasattr(os, "getloadavg"):
        return "load average unknown"
    a, b, c = os.getloadavg()
    return f"load average {a:.2f}, {b:.2f}, {c:.2f} on {os.cpu_count()} CPUs"
