from .config_affordtraj_ur7e_freedrive import AffordTrajUR7eFreedriveConfig

__all__ = ["AffordTrajUR7eFreedriveConfig"]
