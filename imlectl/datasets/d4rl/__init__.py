"""D4RL-format datasets: the raw-artifact schema, download and import."""
