"""3D-IntPhys."""
