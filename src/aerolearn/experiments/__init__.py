"""aerolearn.experiments."""
