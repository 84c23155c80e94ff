"""The state-action-text dataset ("Phys-GT"): per-episode files, the consolidated on-disk
dataset (``episodes.py``) and the torch window dataset used for training (``windows.py``)."""
