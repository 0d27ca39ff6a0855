"""The simulated world the robot walks in: scenario files, the MuJoCo world geometry built from
them, the ground-truth oracle for evaluation, and the simulated cameras that ray-cast against it.

Apart from control: ``robot_host`` uses it in simulation only; the tools use it for evaluation.
"""
