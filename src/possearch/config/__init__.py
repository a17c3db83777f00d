"""Configuration: validated scenarios, presets, overrides."""
