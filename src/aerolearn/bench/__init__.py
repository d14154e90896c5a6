"""aerolearn.bench."""
