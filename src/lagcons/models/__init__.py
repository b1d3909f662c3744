"""Robot models: URDF reading, the Slotine-Li regressor, base parameters, the paper arms."""
