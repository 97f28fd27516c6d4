"""Real-time set-up of the plant process, as grasp-rt's ``setup``: lock memory, pin to a CPU,
ask for SCHED_FIFO; each refusal is reported once, none is fatal."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass, field

_MCL_CURRENT = 1
_MCL_FUTURE = 2


@dataclass
class RtGrant:
    """What the operating system granted (``grasp_records::RtRecord``)."""

    memory_locked: bool = False
    pinned_cpu: int | None = None
    fifo_priority: int | None = None
    refusals: list[str] = field(default_factory=list)

    def record(self) -> dict[str, object]:
        """The ``rt`` part of plant-summary.json."""
        return {
            "memory_locked": self.memory_locked,
            "pinned_cpu": self.pinned_cpu,
            "fifo_priority": self.fifo_priority,
        }


def setup(cpu: int | None, fifo: int | None) -> RtGrant:
    """Locks memory, pins to ``cpu`` and asks for SCHED_FIFO ``fifo`` (each when possible)."""
    g = RtGrant()
    libc_name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(libc_name or "libc.so.6", use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            g.memory_locked = True
        else:
            g.refusals.append(f"mlockall refused: {os.strerror(ctypes.get_errno())}")
    except OSError as e:
        g.refusals.append(f"mlockall unavailable: {e}")
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            g.pinned_cpu = cpu
        except OSError as e:
            g.refusals.append(f"pinning to cpu {cpu} refused: {e.strerror}")
    if fifo is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))
            g.fifo_priority = fifo
        except OSError as e:
            g.refusals.append(f"SCHED_FIFO {fifo} refused: {e.strerror}")
    return g


def peak_rss_kb() -> int | None:
    """Peak resident memory (VmHWM), kB."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None
