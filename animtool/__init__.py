"""animtool: push-reaction clips for human characters (Kudoh & Ikeuchi balance model).

Heavy libraries (Pinocchio, CasADi, pxr) are imported lazily by the modules that need
them, so that ``animtool --help`` stays fast.
"""

__version__ = "0.1.0"
