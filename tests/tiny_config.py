"""The tiny demo-preset config of the end-to-end tests, in one place; each test sizes it."""


def tiny_toml(*, ablations: bool = False, max_objects: int = 3, frames: int = 2,
              width: int = 160, height: int = 120, grasp_points: int = 5,
              suction_points: int = 10, rotations: int = 4, standoffs: int = 1) -> str:
    """A demo-preset TOML: few small frames (3 fused views) and few candidates."""
    return f"""preset = "demo"
ablations = {str(ablations).lower()}
[scene]
min_objects = 1
max_objects = {max_objects}
[frames]
frames_per_scene = {frames}
fused_views = 3
[frames.camera]
width = {width}
height = {height}
[candidates]
grasp_points_per_object = {grasp_points}
suction_points_per_object = {suction_points}
grasp_rotations = {rotations}
grasp_standoffs = {standoffs}
"""
