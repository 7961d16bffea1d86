"""uavcomm: joint communication and action learning for UAV swarms (Zhou, Li, Zhang, Drones 2022)."""

__version__ = "0.1.0"
