"""Configuration: the schemas the stages take, and loaders for the files users bring
(robot_localization parameter files, ddr-replay's native TOML/YAML, built-in presets)."""
