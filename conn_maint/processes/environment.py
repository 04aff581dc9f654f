"""What a mission needs of this machine, checked before anything of ROS is loaded: rcl itself ends
a process whose RMW_IMPLEMENTATION names a middleware it was not loaded with (exit 102, one
C-level line), so the check comes first, in plain Python."""

from __future__ import annotations

import os
import sys

from ..errors import BadInput

RMW = "rmw_fastrtps_cpp"  # the middleware the missions' transport profile (dds.py) is written for


def check(localhost: bool) -> None:
    """What a mission needs of this machine, before any process starts (SupervisorError, naming
    it): the middleware RMW_IMPLEMENTATION asks for, and a loopback that carries datagrams when
    discovery is localhost only (in a network namespace whose loopback is down, the nodes wait a
    minute and report that they were not discovered)."""
    wanted = os.environ.get("RMW_IMPLEMENTATION", "")
    if wanted and wanted != RMW and not _library_found(f"lib{wanted}.so"):
        raise EnvironmentProblem(
            f"RMW_IMPLEMENTATION={wanted}: not installed here (lib{wanted}.so is on no library "
            f"path; {RMW} is); unset it or install that middleware"
        )
    if localhost and not _loopback_carries():
        raise EnvironmentProblem(
            "the loopback interface does not carry datagrams (a datagram to 127.0.0.1 did not "
            "arrive: is lo down in this network namespace?); localhost-only discovery needs it: "
            "bring it up (ip link set lo up) or use --network"
        )


class EnvironmentProblem(BadInput):
    """This machine cannot run a mission as asked (exit 2, nothing started)."""


def _library_found(name: str) -> bool:
    dirs = [d for d in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if d]
    dirs += [os.path.join(sys.prefix, "lib"), "/usr/lib", "/usr/local/lib", "/opt/ros/jazzy/lib"]
    return any(os.path.exists(os.path.join(d, name)) for d in dirs)


def _loopback_carries(timeout_s: float = 0.5) -> bool:
    import socket

    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            sock.settimeout(timeout_s)
            sock.sendto(b"conn_maint", sock.getsockname())
            return sock.recv(16) == b"conn_maint"
    except OSError:
        return False
