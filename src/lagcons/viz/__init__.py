"""Figures (matplotlib) and 3D playback (MeshCat): they only read a finished Trajectory."""
