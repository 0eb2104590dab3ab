"""The machine a benchmark ran on, as one line for BENCHMARKS.md (shared by the bench scripts)."""

import os
import platform


def machine() -> str:
    """CPU model, core count, OS and Python version, e.g. 'AMD EPYC, 2 CPUs, Linux 6.18, Python
    3.11.7'."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}")
