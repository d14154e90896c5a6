"""aerolearn.parallel."""
