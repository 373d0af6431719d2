from .model import GO1_XML, RobotIndex, SensorLayout, build_model, build_spec
from .terrain import TERRAINS, GroundHeight, TerrainSpec, parse_terrain

__all__ = ["GO1_XML", "RobotIndex", "SensorLayout", "build_model", "build_spec", "TERRAINS", "GroundHeight",
           "TerrainSpec", "parse_terrain"]
