from .config_affordtraj_scripted import AffordTrajScriptedConfig

__all__ = ["AffordTrajScriptedConfig"]
