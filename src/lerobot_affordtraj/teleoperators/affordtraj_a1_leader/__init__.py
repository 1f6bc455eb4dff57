from .config_affordtraj_a1_leader import AffordTrajA1LeaderConfig

__all__ = ["AffordTrajA1LeaderConfig"]
