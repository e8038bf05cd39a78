"""simmees: Sim-MEES grasping data for modular end-effector systems, on pybullet + trimesh."""

__version__ = "0.1.0"
