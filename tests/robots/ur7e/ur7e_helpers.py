"""Plain helpers of the UR7e tests (fixtures: `conftest.py`)."""

import time

Q0 = (0.1, -1.6, 1.5, -1.4, -1.57, 0.2)
JOINTS = [f"joint_{i}.pos" for i in range(1, 7)]
#: Every RTDEControlInterface method that can move the arm.
MOTION_METHODS = (
    "servoJ",
    "servoL",
    "servoC",
    "speedJ",
    "speedL",
    "moveJ",
    "moveL",
    "moveJ_IK",
    "moveL_FK",
    "movePath",
    "moveUntilContact",
    "forceMode",
    "directTorque",
    "teachMode",
    "freedriveMode",
    "jogStart",
    "toolContact",
    "sendCustomScript",
    "sendCustomScriptFile",
    "sendCustomScriptFunction",
)


def wait_for(predicate, timeout=30.0, what="condition"):
    """Poll `predicate` until it holds; the timeout only bounds a hang (a fast machine returns at once)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not reached within {timeout} s")
        time.sleep(0.01)
