"""graspability package."""
