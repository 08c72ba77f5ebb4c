"""skydodge: see a flying obstacle through one forward camera, track it, and learn to avoid it.

Importing the package registers its Gymnasium environments, ``skydodge/Avoid-v0`` (true obstacle
state) and ``skydodge/AvoidVision-v0`` (camera frames); their modules load only when made.
"""

import gymnasium

__version__ = "0.1.0"

gymnasium.register(id="skydodge/Avoid-v0", entry_point="skydodge.envs.avoid:AvoidEnv")
gymnasium.register(id="skydodge/AvoidVision-v0", entry_point="skydodge.envs.avoid:AvoidVisionEnv")
