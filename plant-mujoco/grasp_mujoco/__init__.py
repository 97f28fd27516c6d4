"""plant-mujoco: the grasped object in MuJoCo, a plant process for rt-loop that speaks the grasp
protocol (PROTOCOL.md) from Python."""

__all__ = ["cli", "link", "model", "plant", "protocol", "records", "rt", "run", "scenario"]
