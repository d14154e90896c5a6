"""aerolearn.estimation."""
