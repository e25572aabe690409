"""mole: MOLe (Nagabandi, Finn, Levine) -- continual online adaptation for model-based RL."""

__version__ = "0.1.0"
