"""The character: its skeleton, forward kinematics and Jacobians, proportions, joint turns, mirroring."""
