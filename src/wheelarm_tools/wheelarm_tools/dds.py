"""Fast DDS discovery for processes started together: the main job's stack, the tests.

Fast DDS (the default RMW) announces a new participant five times, 0.1 s apart, and
then every 3 s. Processes started at the same moment, as the main job starts its four,
miss each other's first announcements while they are still importing, and then find each
other only at the next 3 s announcement: the demo's start-up waited 3 s for it in most
runs (``lifecycle configure`` after ``wait_for_service``, measured on a 2-core machine).
:data:`QUICK_START_PROFILE` announces thirty times in the first 3 s, so that a process
that comes up within that window is found at once; the steady state (one announcement
every 3 s, a 20 s lease) is Fast DDS's own.

:func:`quick_discovery_env` gives it to a child's environment only where it has a say: the
RMW is Fast DDS (``RMW_IMPLEMENTATION`` unset or ``rmw_fastrtps_*``) and the user has not
named a profile file of their own (``FASTRTPS_DEFAULT_PROFILES_FILE``).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Mapping, MutableMapping
from pathlib import Path

from wheelarm_control.files import write_text_atomic

__all__ = ["PROFILES_VARIABLE", "QUICK_START_PROFILE", "quick_discovery_env", "this_process_too"]

#: The variable Fast DDS 2.x (ROS 2 Jazzy) reads its XML profiles from.
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"

#: The default participant profile: initial announcements 30 × 0.1 s (Fast DDS: 5 × 0.1 s).
QUICK_START_PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- wheelarm: a participant announces itself 30 times in its first 3 s (Fast DDS: 5 times
     in 0.5 s), so that processes started together find each other at once -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="wheelarm_quick_start" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def quick_discovery_env(env: MutableMapping[str, str], directory: Path) -> Path | None:
    """Write :data:`QUICK_START_PROFILE` to ``directory/fastdds_profile.xml`` and name it in
    ``env``, unless the RMW is not Fast DDS or ``env`` already names a profile file.

    Returns the file written, or None where ``env`` was left as it was.
    """
    rmw = env.get("RMW_IMPLEMENTATION", "")
    if (rmw and not rmw.startswith("rmw_fastrtps")) or env.get(PROFILES_VARIABLE):
        return None
    path = write_text_atomic(Path(directory) / "fastdds_profile.xml", QUICK_START_PROFILE)
    env[PROFILES_VARIABLE] = os.fspath(path)
    return path


@contextlib.contextmanager
def this_process_too(env: Mapping[str, str]) -> Iterator[None]:
    """The profile ``env`` names for the participants made in this block, in this process.

    Fast DDS reads the variable when a process makes its first participant. The main job's
    own lifecycle client is made just before its children: with Fast DDS's default (5
    announcements, then every 3 s) it had stopped announcing itself by the time the
    controller came up, and the controller found it only 3 s later, in half of the runs.
    The variable is put back as it was afterwards. Where this process already names a
    profile, or ``env`` names none, nothing changes.
    """
    path = env.get(PROFILES_VARIABLE)
    if not path or os.environ.get(PROFILES_VARIABLE):
        yield
        return
    os.environ[PROFILES_VARIABLE] = path
    try:
        yield
    finally:
        os.environ.pop(PROFILES_VARIABLE, None)
