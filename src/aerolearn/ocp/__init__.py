"""aerolearn.ocp."""
