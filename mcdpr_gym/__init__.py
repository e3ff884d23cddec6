"""mcdpr-gym: simulator, planners and environments for mobile cable-driven parallel robots."""
