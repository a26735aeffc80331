"""The process environment a ROS 2 node of this package needs, set by the launcher itself (no shell setup).

A pip-installed ROS 2 (the ``[ros]`` extra) keeps its shared libraries in ``<venv>/lib`` and in
``site-packages/ros_*.libs``; the dynamic loader reads ``LD_LIBRARY_PATH`` only when a process starts,
so a process without those folders on it re-executes itself with them (:func:`prepare_process`). The
middleware settings (``RMW_IMPLEMENTATION``, the Fast DDS profile, the discovery range, the domain) are
read when rclpy starts its context, so they are set in the process itself.

DDS modes (:data:`DDS_MODES`), what each sends where (measured, docs/ros.md):

* ``shm`` (default): Fast DDS with the shared-memory transport only (``data/fastdds_shm.xml``) and
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``. No IP socket is bound and no IP packet is sent;
  peers are processes on this machine that use the same profile. ``LOCALHOST`` is not used here:
  rmw_fastrtps then adds a UDPv4 unicast locator and the 127.0.0.1 initial peer, and Fast DDS opens UDP
  sockets again (bound to 0.0.0.0).
* ``localhost``: shared memory plus UDPv4 restricted to 127.0.0.1 (``data/fastdds_localhost.xml``) and
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: discovers, and is discovered by, a stock ROS 2 system on
  this machine; every UDP datagram goes to 127.0.0.1.
* ``system``: the caller's own middleware settings, untouched (a ROS 2 system spread over machines).
"""

from __future__ import annotations

import os
import sys
import sysconfig
from importlib import resources
from pathlib import Path
from typing import Mapping, Sequence

from ..errors import InputError

#: The DDS modes of :func:`ros_environment`.
DDS_MODES = ("shm", "localhost", "system")
#: The Fast DDS profile (package data) of each mode that ships one.
PROFILES = {"shm": "fastdds_shm.xml", "localhost": "fastdds_localhost.xml"}
#: The RMW the profiles are written for.
RMW = "rmw_fastrtps_cpp"
#: Variables that would add UDP locators or peers behind a profile's back; cleared in ``shm`` and ``localhost``.
CLEARED = ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "ROS_LOCALHOST_ONLY", "ROS_SUPER_CLIENT",
           "FASTDDS_BUILTIN_TRANSPORTS", "RMW_FASTRTPS_USE_QOS_FROM_XML")
#: Set in a process this module re-executed, so that it never re-executes twice.
REEXEC_GUARD = "NNWS_ROS_REEXEC"
#: Names the mode a process was prepared for.
MODE_VARIABLE = "NNWS_ROS_DDS"
#: Range of ``ROS_DOMAIN_ID`` values ROS 2 accepts on Linux without port clashes.
DOMAIN_RANGE = (0, 101)


def profile_path(mode: str) -> Path:
    """The Fast DDS XML profile of ``mode`` (``shm`` or ``localhost``), a file inside the installed package."""
    if mode not in PROFILES:
        raise InputError(f"mode {mode!r} ships no Fast DDS profile; one of {', '.join(PROFILES)} does")
    path = Path(str(resources.files("nnwarmstart") / "data" / PROFILES[mode]))
    if not path.is_file():
        raise InputError(f"the Fast DDS profile {path} is missing from the installation")
    return path


def library_dirs() -> list[str]:
    """The folders holding a pip-installed ROS 2's shared libraries (``<prefix>/lib``, ``ros_*.libs``)."""
    dirs = [os.path.join(sys.prefix, "lib")]
    for key in ("platlib", "purelib"):
        site = Path(sysconfig.get_paths()[key])
        if site.is_dir():
            dirs.extend(str(p) for p in sorted(site.glob("ros_*.libs")) if p.is_dir())
    return list(dict.fromkeys(dirs))


def _missing_dirs(env: Mapping[str, str]) -> list[str]:
    have = set(p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p)
    return [d for d in library_dirs() if d not in have]


def ros_environment(mode: str = "shm", env: Mapping[str, str] | None = None,
                    domain_id: int | None = None) -> dict[str, str]:
    """``env`` (default ``os.environ``) with what a node in DDS ``mode`` needs (module docstring):
    the library folders on ``LD_LIBRARY_PATH``, and for ``shm``/``localhost`` the RMW, its profile and the
    discovery range; ``domain_id`` sets ``ROS_DOMAIN_ID``; ``ORT_DISABLE_TELEMETRY=1`` unless set. Returns a
    new dict; changes nothing."""
    if mode not in DDS_MODES:
        raise InputError(f"dds mode must be one of {', '.join(DDS_MODES)}, got {mode!r}")
    out = dict(os.environ if env is None else env)
    missing = _missing_dirs(out)
    if missing:
        out["LD_LIBRARY_PATH"] = os.pathsep.join(missing + [p for p in out.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p])
    if mode == "system":
        out.setdefault("RMW_IMPLEMENTATION", RMW)
    else:
        profile = str(profile_path(mode))
        for name in CLEARED:
            out.pop(name, None)
        out["RMW_IMPLEMENTATION"] = RMW
        out["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
        out["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT" if mode == "shm" else "LOCALHOST"
    if domain_id is not None:
        if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not DOMAIN_RANGE[0] <= domain_id <= DOMAIN_RANGE[1]:
            raise InputError(f"domain_id must be an integer in {DOMAIN_RANGE[0]}..{DOMAIN_RANGE[1]}, got {domain_id!r}")
        out["ROS_DOMAIN_ID"] = str(domain_id)
    # onnxruntime's telemetry sends DNS queries off the machine unless told not to (core.disable_onnxruntime_telemetry)
    out.setdefault("ORT_DISABLE_TELEMETRY", "1")
    out[MODE_VARIABLE] = mode
    return out


def prepare_process(mode: str, command: Sequence[str], domain_id: int | None = None) -> None:
    """Give this process the environment of :func:`ros_environment`: set it in ``os.environ`` or, when the
    dynamic loader needs folders this process did not start with, re-execute ``python *command`` (e.g.
    ``["-m", "nnwarmstart.ros_node", ...]`` or ``[script, ...]``) with it, once (:data:`REEXEC_GUARD`).
    Call before rclpy is imported."""
    env = ros_environment(mode, domain_id=domain_id)
    if _missing_dirs(os.environ) and os.environ.get(REEXEC_GUARD) != "1":
        env[REEXEC_GUARD] = "1"
        sys.stdout.flush()
        sys.stderr.flush()
        os.execve(sys.executable, [sys.executable, *command], env)
    for name in [k for k in os.environ if k not in env]:
        del os.environ[name]
    os.environ.update(env)
