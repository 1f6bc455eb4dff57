"""Tests of the UR7e follower against a fake RTDE controller process, a
fake Robotiq URCap and fake cameras."""
