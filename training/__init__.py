"""Training of learned followers (stable-baselines3); needs the ``train`` extra."""
